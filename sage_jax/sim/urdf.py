"""Import a PartNet-Mobility style folder (`mobility.urdf`, `textured_objs/*.obj`,
`semantics.txt`) as a blueprint that the env steps like the procedural ones.

- The actuated joint is the one whose child link `semantics.txt` calls `slider` (prismatic) or
  `hinge` (revolute), the first such link by name unless `target=` names one; its subtree is
  the moving part, every other link is welded at its zero pose.
- Meshes become convex hulls (trimesh): each mesh is split into connected pieces; a closed
  piece whose hull is more than `concavity` times its volume is cut in half across its longest
  side, recursively (at most `max_depth` cuts deep); hulls are capped at `max_hull_vertices`.
- Frames: URDF is z-up (`up="y"` turns y-up assets such as raw PartNet meshes), the object's
  front is assumed to face -x; the object frame's origin is put at the bottom of the front, in
  the middle across, as for the procedural objects.
- P_s comes from the URDF joint (axis, origin, limits; a `continuous` joint gets [0, π]). G_set
  is the front-most centimetre of the moving part (where a handle sticks out), pinched across
  its thinner side, as an `EdgeGrip`; the hulls there are labelled handle.
- Collision is as for the procedural objects: only the moving part's front (its hulls within
  `TOUCH_DEPTH` of its front-most point) touches the fingers.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import xml.etree.ElementTree as ET
import xml.parsers.expat

import jax.numpy as jnp
import numpy as np
import trimesh
from scipy.spatial import QhullError

from sage_jax.concepts import assets
from sage_jax.concepts import blueprints as bp
from sage_jax.concepts import transforms as tf

SEMANTIC_JOINTS = {"slider": bp.PRISMATIC, "hinge": bp.REVOLUTE}
URDF_JOINT_TYPES = ("prismatic", "revolute", "continuous", "fixed")
GRASP_DEPTH = 0.01  # the front-most slab of the part that holds its grasps (m)
GRASP_INSET = 0.008  # how far behind the front-most surface the fingers close (m)
TOUCH_DEPTH = 0.08  # the part's hulls within this of its front-most point touch the fingers (m)
MIN_THICKNESS = 1e-3  # a hull thinner than this in any direction is thickened to it (m)


class UrdfError(ValueError):
    """A folder, URDF, mesh or semantics file that cannot be imported; names file and line."""


@dataclasses.dataclass(frozen=True)
class ImportOptions:
    """How meshes become hulls and how the asset is oriented and scaled."""

    max_hull_vertices: int = 32
    concavity: float = 1.5
    max_depth: int = 3
    up: str = "z"
    scale: float = 1.0
    target: str | None = None


@dataclasses.dataclass(frozen=True)
class _Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # [4, 4] child frame in the parent frame
    axis: np.ndarray  # [3] in the child frame
    limits: tuple[float, float]


@dataclasses.dataclass(frozen=True)
class _Mesh:
    path: pathlib.Path
    origin: np.ndarray  # [4, 4] mesh frame in the link frame
    where: str  # "file:line" of its <mesh> element


# ---- parsing ---------------------------------------------------------------------------------
def _parse_xml(path: pathlib.Path) -> tuple[ET.Element, dict[ET.Element, int]]:
    """The XML tree of `path` and each element's line number."""
    if not path.is_file():
        raise UrdfError(f"missing file: {path}")
    builder, lines = ET.TreeBuilder(), {}
    parser = xml.parsers.expat.ParserCreate()
    parser.StartElementHandler = lambda tag, attrs: lines.__setitem__(
        builder.start(tag, attrs), parser.CurrentLineNumber)
    parser.EndElementHandler = builder.end
    parser.CharacterDataHandler = builder.data
    try:
        parser.Parse(path.read_bytes(), True)
    except xml.parsers.expat.ExpatError as e:
        reason = xml.parsers.expat.ErrorString(e.code)
        raise UrdfError(f"{path}:{e.lineno}: malformed XML ({reason})") from e
    return builder.close(), lines


def _floats(el: ET.Element | None, attr: str, n: int, default: tuple, where: str) -> np.ndarray:
    """`n` floats from attribute `attr` of `el` (`default` when absent)."""
    text = None if el is None else el.get(attr)
    if text is None:
        return np.asarray(default, np.float64)
    try:
        values = np.asarray([float(v) for v in text.split()], np.float64)
    except ValueError:
        values = np.zeros(0)
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise UrdfError(f"{where}: <{el.tag} {attr}='{text}'> needs {n} finite numbers")
    return values


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll); [3] -> [3, 3]."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(el: ET.Element, where: str) -> np.ndarray:
    """The 4×4 transform of `el`'s <origin> child (identity when absent)."""
    origin = el.find("origin")
    t = np.eye(4)
    t[:3, :3] = _rpy_matrix(_floats(origin, "rpy", 3, (0, 0, 0), where))
    t[:3, 3] = _floats(origin, "xyz", 3, (0, 0, 0), where)
    return t


def read_semantics(path: pathlib.Path) -> dict[str, tuple[str, str]]:
    """link name -> (joint word, label) from `semantics.txt` lines `link_0 hinge door`."""
    if not path.is_file():
        raise UrdfError(f"missing file: {path}")
    try:
        text = path.read_text()
    except UnicodeDecodeError as e:
        raise UrdfError(f"{path}: not UTF-8 text ({e})") from e
    out = {}
    for number, line in enumerate(text.splitlines(), 1):
        words = line.split()
        if not words:
            continue
        if len(words) != 3:
            raise UrdfError(f"{path}:{number}: expected '<link> <joint word> <label>', got "
                            f"'{line.strip()}'")
        out[words[0]] = (words[1], words[2])
    return out


def read_urdf(path: pathlib.Path) -> tuple[dict[str, list[_Mesh]], list[_Joint]]:
    """Links (name -> meshes) and joints of a URDF file."""
    root, lines = _parse_xml(path)
    where = lambda el: f"{path}:{lines.get(el, '?')}"
    if root.tag != "robot":
        raise UrdfError(f"{where(root)}: the root element is <{root.tag}>, not <robot>")
    links: dict[str, list[_Mesh]] = {}
    for link in root.iter("link"):
        name = link.get("name")
        if not name:
            raise UrdfError(f"{where(link)}: <link> without a name")
        shapes = link.findall("collision") or link.findall("visual")
        meshes = []
        for shape in shapes:
            mesh = shape.find("geometry/mesh")
            if mesh is None:
                continue
            if not mesh.get("filename"):
                raise UrdfError(f"{where(mesh)}: <mesh> without a filename")
            meshes.append(_Mesh(path.parent / mesh.get("filename"), _origin(shape, where(shape)),
                                where(mesh)))
        links[name] = meshes
    joints = []
    for joint in root.iter("joint"):
        kind = joint.get("type")
        if kind not in URDF_JOINT_TYPES:
            raise UrdfError(f"{where(joint)}: joint '{joint.get('name')}' has type '{kind}'; "
                            f"allowed: {', '.join(URDF_JOINT_TYPES)}")
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            raise UrdfError(f"{where(joint)}: joint '{joint.get('name')}' needs <parent> and "
                            "<child>")
        for end in (parent.get("link"), child.get("link")):
            if end not in links:
                raise UrdfError(f"{where(joint)}: joint '{joint.get('name')}' names unknown "
                                f"link '{end}'")
        limit = joint.find("limit")
        if kind == "continuous":
            limits = (0.0, math.pi)
        elif kind == "fixed":
            limits = (0.0, 0.0)
        else:
            lo = _floats(limit, "lower", 1, (math.nan,), where(joint))[0]
            hi = _floats(limit, "upper", 1, (math.nan,), where(joint))[0]
            if not lo < hi:
                raise UrdfError(f"{where(joint)}: joint '{joint.get('name')}' needs a <limit> "
                                "with lower < upper")
            limits = (float(lo), float(hi))
        axis = _floats(joint.find("axis"), "xyz", 3, (1, 0, 0), where(joint))
        if np.linalg.norm(axis) < 1e-9:
            raise UrdfError(f"{where(joint)}: joint '{joint.get('name')}' has a zero axis")
        joints.append(_Joint(joint.get("name", ""), kind, parent.get("link"), child.get("link"),
                             _origin(joint, where(joint)), axis / np.linalg.norm(axis), limits))
    return links, joints


# ---- meshes -> convex hulls ------------------------------------------------------------------
def _load_mesh(mesh: _Mesh) -> trimesh.Trimesh:
    if not mesh.path.is_file():
        raise UrdfError(f"{mesh.where}: mesh file not found: {mesh.path}")
    try:
        loaded = trimesh.load(mesh.path, force="mesh", process=True)
    except Exception as e:  # trimesh raises many kinds on a bad file
        raise UrdfError(f"{mesh.where}: cannot read mesh {mesh.path}: {e}") from e
    if (not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0
            or len(loaded.vertices) == 0 or loaded.vertices.shape[1] != 3):
        raise UrdfError(f"{mesh.where}: mesh {mesh.path} has no 3-D faces")
    if not np.all(np.isfinite(loaded.vertices)):
        raise UrdfError(f"{mesh.where}: mesh {mesh.path} has non-finite vertices")
    return loaded


def _cap_vertices(points: np.ndarray, limit: int) -> np.ndarray:
    """At most `limit` of `points`, spread by farthest-point sampling; [N, 3] -> [<=limit, 3]."""
    if len(points) <= limit:
        return points
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))]
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < limit:
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return points[chosen]


def _hull_points(points: np.ndarray) -> np.ndarray:
    """The vertices of the convex hull of `points`; a flat or sliver set (as scanned meshes
    carry) is first given MIN_THICKNESS along each principal direction it lacks, so MuJoCo
    never meets a coplanar hull."""
    centred = points - points.mean(0)
    _, _, directions = np.linalg.svd(centred, full_matrices=True)
    for direction in directions:
        if np.ptp(centred @ direction) < MIN_THICKNESS:
            offset = 0.5 * MIN_THICKNESS * direction
            points = np.concatenate([points - offset, points + offset])
    return trimesh.convex.convex_hull(points).vertices


def _winding_number(triangles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Generalised winding number of a closed surface at each point (1 inside, 0 outside):
    the triangles' solid angles (Van Oosterom–Strackee) over 4π; [F, 3, 3], [N, 3] -> [N]."""
    out = np.zeros(len(points))
    for start in range(0, len(points), 256):
        r = triangles[None, :, :, :] - points[start:start + 256, None, None, :]  # [n, F, 3, 3]
        a, b, c = r[..., 0, :], r[..., 1, :], r[..., 2, :]
        la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
        det = np.einsum("nfk,nfk->nf", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("nfk,nfk->nf", a, b) * lc
               + np.einsum("nfk,nfk->nf", b, c) * la + np.einsum("nfk,nfk->nf", c, a) * lb)
        out[start:start + 256] = 2 * np.arctan2(det, den).sum(axis=1) / (4 * np.pi)
    return out


def _fill(piece: trimesh.Trimesh, hull: np.ndarray, samples: int = 2000) -> float:
    """Fraction of the convex hull of `hull` [V, 3] that lies inside the closed `piece`
    (Monte-Carlo, fixed seed); 1 for a convex piece."""
    h = trimesh.convex.convex_hull(hull)
    rng = np.random.default_rng(0)
    lo, hi = h.bounds
    points = rng.uniform(lo, hi, (samples, 3))
    offsets = np.einsum("fk,fk->f", h.face_normals, h.triangles[:, 0, :])
    inside_hull = (points @ h.face_normals.T <= offsets + 1e-9).all(axis=1)
    if not inside_hull.any():
        return 1.0
    return float((_winding_number(piece.triangles, points[inside_hull]) > 0.5).mean())


def _decompose(piece: trimesh.Trimesh, points: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               options: ImportOptions, depth: int) -> list[np.ndarray]:
    """Hulls covering the part of `piece` inside the box [lo, hi], whose surface points (with
    the cut sections on the box's faces) are `points`."""
    hull = _hull_points(points)
    if depth < options.max_depth and _fill(piece, hull) < 1.0 / options.concavity:
        axis = int(np.argmax(hi - lo))
        middle = 0.5 * (lo[axis] + hi[axis])
        normal = np.eye(3)[axis]
        section = trimesh.intersections.mesh_plane(piece, normal, normal * middle).reshape(-1, 3)
        section = section[np.all((section >= lo - 1e-9) & (section <= hi + 1e-9), axis=1)]
        below, above = points[points[:, axis] <= middle], points[points[:, axis] >= middle]
        if len(section) and len(below) and len(above):
            hi_below, lo_above = hi.copy(), lo.copy()
            hi_below[axis] = lo_above[axis] = middle
            return (_decompose(piece, np.concatenate([below, section]), lo, hi_below, options,
                               depth + 1)
                    + _decompose(piece, np.concatenate([above, section]), lo_above, hi, options,
                                 depth + 1))
    return [_cap_vertices(hull, options.max_hull_vertices)]


def convex_pieces(mesh: trimesh.Trimesh, options: ImportOptions) -> list[np.ndarray]:
    """Hull vertex sets [V, 3] (V <= max_hull_vertices) that together cover `mesh`: one per
    connected piece, a closed non-convex piece cut in halves (see the module docstring)."""
    out = []
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, len(mesh.faces))
    for label in np.unique(labels):
        piece = mesh.submesh([np.flatnonzero(labels == label)], append=True, repair=False)
        if not piece.is_watertight:
            out.append(_cap_vertices(_hull_points(piece.vertices), options.max_hull_vertices))
            continue
        lo, hi = piece.bounds
        out += _decompose(piece, np.asarray(piece.vertices), lo, hi, options, 0)
    return out


# ---- the blueprint ---------------------------------------------------------------------------
def _link_frames(links: dict, joints: list[_Joint]) -> dict[str, np.ndarray]:
    """Each link's 4×4 frame in the URDF root frame, at every joint's zero position."""
    children = {j.child for j in joints}
    roots = [name for name in links if name not in children]
    frames = {name: np.eye(4) for name in roots}
    pending = list(joints)
    while pending:
        ready = [j for j in pending if j.parent in frames]
        if not ready:
            raise UrdfError(f"joints {[j.name for j in pending]} do not connect to a root link")
        for j in ready:
            frames[j.child] = frames[j.parent] @ j.origin
            pending.remove(j)
    return frames


def _subtree(root: str, joints: list[_Joint]) -> set[str]:
    out, frontier = {root}, [root]
    while frontier:
        parent = frontier.pop()
        for j in joints:
            if j.parent == parent and j.child not in out:
                out.add(j.child)
                frontier.append(j.child)
    return out


def _choose_target(semantics: dict, joints: list[_Joint], target: str | None,
                   semantics_path: pathlib.Path) -> tuple[_Joint, str]:
    """The actuated joint and its concept joint type, from semantics.txt."""
    by_child = {j.child: j for j in joints}
    movable = sorted(link for link, (word, _) in semantics.items() if word in SEMANTIC_JOINTS)
    if target is not None:
        if target not in movable:
            raise UrdfError(f"{semantics_path}: target link '{target}' is not a slider or hinge "
                            f"link; those are: {movable}")
        movable = [target]
    for link in movable:
        joint = by_child.get(link)
        if joint is not None and joint.type != "fixed":
            kind = SEMANTIC_JOINTS[semantics[link][0]]
            urdf_kind = bp.PRISMATIC if joint.type == "prismatic" else bp.REVOLUTE
            if kind != urdf_kind:
                raise UrdfError(f"{semantics_path}: link '{link}' is a {semantics[link][0]} but "
                                f"its joint '{joint.name}' is {joint.type}")
            return joint, kind
    raise UrdfError(f"{semantics_path}: no link with a 'slider' or 'hinge' joint that the URDF "
                    "actuates")


def _fmt(values) -> str:
    return " ".join(f"{float(v):.7g}" for v in np.asarray(values).ravel())


def _mat_quat(r: np.ndarray) -> np.ndarray:
    return np.asarray(tf.mat_to_quat(jnp.asarray(r, jnp.float32)), np.float64)


@dataclasses.dataclass(frozen=True, eq=False)
class UrdfBlueprint(bp.Blueprint):
    """An imported object: fixed geometry (its MJCF tree is `template`), free pose only."""

    name: str = "urdf"
    template: ET.Element | str = ""
    handle: assets.Asset = dataclasses.field(default_factory=assets.EdgeGrip)
    param_ranges: bp.RangeTree = dataclasses.field(default_factory=lambda: {"pose": bp.POSE_RANGES})
    spec: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    hull_sources: dict[str, str] = dataclasses.field(default_factory=dict)  # hull -> its mesh

    def base_geoms(self, p):
        return {}

    def handle_params(self, p):
        return {"inset": jnp.float32(GRASP_INSET), "span": jnp.float32(self.spec["span"])}

    def part_specs(self, p):
        f = {k: jnp.asarray(v, jnp.float32) for k, v in self.spec.items()}
        return (bp.PartSpec(
            body=bp.BodyPose(pos=f["body_pos"], quat=f["body_quat"]),
            joint=assets.JointFrame(pos=jnp.zeros(3), axis=f["axis"], range=f["range"]),
            extents=f["extents"], geoms={},
            mount=bp.BodyPose(pos=f["mount_pos"], quat=f["mount_quat"])),)


def load(folder: str | pathlib.Path, options: ImportOptions | None = None) -> UrdfBlueprint:
    """The blueprint of the PartNet-Mobility style object in `folder`."""
    options = options or ImportOptions()
    if options.up not in ("z", "y"):
        raise UrdfError(f"up='{options.up}' unknown; allowed: 'z', 'y'")
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        raise UrdfError(f"not a folder: {folder}")
    urdf_path, semantics_path = folder / "mobility.urdf", folder / "semantics.txt"
    links, joints = read_urdf(urdf_path)
    semantics = read_semantics(semantics_path)
    unknown = sorted(set(semantics) - set(links))
    if unknown:
        raise UrdfError(f"{semantics_path}: links {unknown} are not in {urdf_path}")
    joint, kind = _choose_target(semantics, joints, options.target, semantics_path)

    # Root frame -> z-up, scaled; then the object frame at the bottom-front-middle.
    up = np.eye(4)
    if options.up == "y":
        up[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # +90° about x: +y becomes +z
    up[:3, :3] *= options.scale
    frames = {k: up @ v for k, v in _link_frames(links, joints).items()}
    moving = _subtree(joint.child, joints)
    meshes = [(link, m, trimesh.Trimesh.apply_transform(_load_mesh(m), frames[link] @ m.origin))
              for link, ms in links.items() for m in ms]
    if not any(link in moving for link, _, _ in meshes):
        raise UrdfError(f"{urdf_path}: the moving link '{joint.child}' has no mesh")
    every = np.concatenate([mesh.vertices for _, _, mesh in meshes])
    lo, hi = every.min(0), every.max(0)
    for _, _, mesh in meshes:  # into the object frame
        mesh.apply_translation(-np.array([lo[0], 0.5 * (lo[1] + hi[1]), lo[2]]))

    # The part frame: the moving link's frame (the joint's child frame: its axis goes through
    # the origin); the scale is already in the vertices, so only the rotation is kept.
    part_rot = frames[joint.child][:3, :3] / options.scale
    part_pos = frames[joint.child][:3, 3] - np.array([lo[0], 0.5 * (lo[1] + hi[1]), lo[2]])
    to_part = lambda x: (x - part_pos) @ part_rot  # object -> part frame, [N, 3]
    part_points = np.concatenate([m.vertices for link, _, m in meshes if link in moving])
    front = part_points[:, 0].min()
    slab = part_points[part_points[:, 0] < front + GRASP_DEPTH]
    centre = np.array([front, *(0.5 * (slab[:, 1:].min(0) + slab[:, 1:].max(0)))])
    extent = slab.max(0) - slab.min(0)
    horizontal = extent[1] >= extent[2]
    # Handle frame: outward normal -x, the grasped edge along +y_h (-y or -z of the object).
    mount = np.array([[-1, 0, 0], [0, -1, 0], [0, 0, 1]] if horizontal
                     else [[-1, 0, 0], [0, 0, -1], [0, -1, 0]], np.float64)
    local = to_part(part_points)

    obj = ET.Element("mujoco", model=f"urdf_{folder.name}")
    asset = ET.SubElement(obj, "asset")
    body = ET.SubElement(ET.SubElement(obj, "worldbody"), "body", name="object")
    ET.SubElement(body, "inertial", pos="0 0 0", mass="1", diaginertia="0.01 0.01 0.01")
    part = ET.SubElement(body, "body", name="part", pos=_fmt(part_pos),
                         quat=_fmt(_mat_quat(part_rot)))
    span = float(np.ptp(local, 0).max())
    ET.SubElement(part, "inertial", pos=_fmt(local.mean(0)), mass="0.5",
                  diaginertia=_fmt([0.5 * span ** 2 / 12] * 3))
    ET.SubElement(part, "joint", name="part_joint", type="slide" if kind == bp.PRISMATIC
                  else "hinge", pos="0 0 0", axis=_fmt(joint.axis), range=_fmt(joint.limits),
                  damping="2" if kind == bp.PRISMATIC else "0.3")
    sources = {}
    for link, source, mesh in meshes:
        try:
            hulls = convex_pieces(mesh, options)
        except (QhullError, ValueError) as e:  # a mesh too degenerate to cover with hulls
            raise UrdfError(f"{source.where}: cannot cover mesh {source.path} with convex "
                            f"hulls: {str(e).splitlines()[0]}") from e
        for hull in hulls:
            name = f"hull_{len(sources)}"
            sources[name] = f"{source.where}: link '{link}', mesh {source.path}"
            if link in moving:
                points = to_part(hull)
                depth = hull[:, 0].min() - front
                role = "handle" if depth < GRASP_DEPTH else "part"
                ET.SubElement(asset, "mesh", name=name, vertex=_fmt(points))
                ET.SubElement(part, "geom", name=f"{role}_{name}", type="mesh", mesh=name,
                              **{"class": "touchable" if depth < TOUCH_DEPTH else "object"})
            else:
                ET.SubElement(asset, "mesh", name=name, vertex=_fmt(hull))
                ET.SubElement(body, "geom", name=f"carcass_{name}", type="mesh", mesh=name,
                              **{"class": "object"})
    slab_local = to_part(slab)
    spec = {
        "body_pos": part_pos, "body_quat": _mat_quat(part_rot), "axis": joint.axis,
        "range": np.asarray(joint.limits),
        "extents": 0.5 * np.ptp(local, 0),
        "mount_pos": to_part(centre[None])[0],
        "mount_quat": _mat_quat(part_rot.T @ mount),
        "span": 0.5 * float(np.ptp(slab_local @ (part_rot.T @ mount)[:, 1])),
    }
    return UrdfBlueprint(name=f"urdf_{folder.name}", template=obj, parts=(("part", kind),),
                         spec=spec, hull_sources=sources)
