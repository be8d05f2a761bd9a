"""Blueprint parameters -> MJCF, and -> batched MJX model fields.

One model is compiled per concept topology (scene + gripper + the topology's object template);
each env then carries its own copy of the few model fields that its object's structural
parameters change (`ModelFields`), so one jit steps thousands of different objects.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
import xml.etree.ElementTree as ET

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from sage_jax.concepts.blueprints import Blueprint, Layout, Params
from sage_jax.concepts.free_objects import SOLVER, TABLE, FreeObject
from sage_jax.types import PyTreeNode

MJCF_DIR = pathlib.Path(__file__).resolve().parents[2] / "mjcf"


class MJCFError(ValueError):
    """A template file that is missing or does not have the elements the blueprint names."""


class ModelFields(PyTreeNode):
    """The per-instance MJX model fields: [nbody, 3|4], [ngeom, 3|4], [njnt, 3|2]."""

    body_pos: jax.Array
    body_quat: jax.Array
    geom_pos: jax.Array
    geom_quat: jax.Array
    geom_size: jax.Array
    geom_rbound: jax.Array
    jnt_pos: jax.Array
    jnt_axis: jax.Array
    jnt_range: jax.Array

    def apply(self, model: mjx.Model) -> mjx.Model:
        """The MJX model with these fields substituted (the rest shared)."""
        return model.replace(**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)})


def _read(path: pathlib.Path) -> ET.Element:
    """Parse one template, with an error naming the file."""
    if not path.is_file():
        raise MJCFError(f"MJCF template not found: {path}")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as e:
        raise MJCFError(f"malformed MJCF template {path}: {e}") from e


def _merge(scene: ET.Element, part: ET.Element) -> None:
    """Append each top-level section of `part` (worldbody, actuator, ...) into `scene`."""
    for section in part:
        if not isinstance(section.tag, str):
            continue
        target = scene.find(section.tag)
        if target is None:
            target = ET.SubElement(scene, section.tag)
        target.extend(list(section))


def compose(*templates: str | ET.Element) -> ET.Element:
    """The scene, the gripper and the objects merged into one MJCF tree; each template names a
    file in mjcf/ or is an MJCF tree itself (an imported object, `free_objects_template`)."""
    root = _read(MJCF_DIR / "scene.xml")
    _merge(root, _read(MJCF_DIR / "gripper.xml"))
    for template in templates:
        _merge(root, template if isinstance(template, ET.Element)
               else _read(MJCF_DIR / f"{template}.xml"))
    return root


ROLES = ("graspable", "support", "passive")


def free_objects_template(objects: tuple[FreeObject, ...], roles: tuple[str, ...] | None = None,
                          table: bool = True) -> ET.Element:
    """An MJCF tree holding the table (unless not `table`) and one body per free object, its
    geoms `<name>_<suffix>` of the class its role names (`ROLES`; default all "graspable"): a
    graspable object moves on a free joint `<name>_joint`; a "support" (the bottom geoms of
    graspable objects rest on it) and a "passive" one (collides with nothing) are static
    bodies. Poses and sizes are placeholders that `write_layout` fills from each object's
    `layout`."""
    roles = roles or ("graspable",) * len(objects)
    if len(roles) != len(objects) or not set(roles) <= set(ROLES):
        raise ValueError(f"roles {roles} for {len(objects)} objects; allowed: {ROLES}")
    root = ET.Element("mujoco", model="free_objects")
    world = ET.SubElement(root, "worldbody")
    t = TABLE
    if table:
        ET.SubElement(world, "geom", name="table", type="box", conaffinity="8", condim="3",
                      pos=_fmt([t["x"], t["y"], 0.5 * t["top"]]),
                      size=_fmt([t["half_x"], t["half_y"], 0.5 * t["top"]]),
                      rgba="0.6 0.6 0.58 1")
    for obj, role in zip(objects, roles, strict=True):
        body = ET.SubElement(world, "body", name=obj.name)
        if role == "graspable":
            ET.SubElement(body, "freejoint", name=f"{obj.name}_joint")
        probe = obj.sample(jax.random.PRNGKey(0))
        colour = {"rgba": _fmt(obj.rgba)} if obj.rgba else {}
        for suffix in obj.geoms(probe):
            # A graspable object's bottom geoms also meet supports.
            bottom = ({"contype": str(_FREE_BIT | _SUPPORT_BIT)}
                      if role == "graspable" and obj.is_bottom(suffix) else {})
            ET.SubElement(body, "geom", {"name": f"{obj.name}_{suffix}", "class": role,
                                         "type": "box", "size": "0.01 0.01 0.01", **colour,
                                         **bottom})
    return root


def free_object_model(objects: tuple[FreeObject, ...], params: tuple[Params, ...],
                      templates: tuple[str | ET.Element, ...] = (),
                      layouts: tuple[Layout, ...] = (),
                      iterations: int = SOLVER["solver_iterations"],
                      ls_iterations: int = SOLVER["ls_iterations"],
                      timestep: float = 0.01) -> mujoco.MjModel:
    """One compiled instance: `templates` laid out by `layouts` and `objects` at `params` on
    the table, with the given solver (by default the one free objects need)."""
    tree = compose(*templates, free_objects_template(objects))
    for layout in (*layouts, *(o.layout(p) for o, p in zip(objects, params, strict=True))):
        tree = write_layout(tree, layout)
    mj = compile_xml(tree)
    mj.opt.iterations, mj.opt.ls_iterations, mj.opt.timestep = iterations, ls_iterations, timestep
    return mj


CONTACTS = ("minimal", "full")
HAND_GEOMS = ("palm", "wrist", "finger_left", "finger_right")
# Contact bits: 2 = the hand against the object, 4 = object geoms of different bodies against
# each other (MuJoCo skips a body and its parent: a part and the carcass it hangs from),
# 8 = free objects (class "graspable") against the table, the floor and each other, 16 = a
# free object's bottom geoms against supports (scene.xml's classes hold the same bits).
_HAND_BIT, _PART_BIT, _FREE_BIT, _SUPPORT_BIT = 2, 4, 8, 16


def with_contacts(root: ET.Element, contacts: str) -> ET.Element:
    """The scene tree with its contact pairs: `minimal`, as the templates say (the fingers
    against the touchable geoms: handle and front panel); `full`, the whole hand (palm, wrist,
    fingers) against every object geom, and the object's parts against each other."""
    if contacts not in CONTACTS:
        raise MJCFError(f"contacts '{contacts}' unknown; allowed: {', '.join(CONTACTS)}")
    if contacts == "minimal":
        return root
    root = ET.fromstring(ET.tostring(root))
    for geom in root.iter("geom"):
        if geom.get("name") in HAND_GEOMS:
            geom.set("contype", str(_HAND_BIT))
            geom.set("condim", "3")
            geom.set("friction", "1.2 0.005 0.0001")
        elif geom.get("class") in ("object", "touchable"):
            geom.set("contype", str(_PART_BIT))
            geom.set("conaffinity", str(_HAND_BIT | _PART_BIT))
            geom.set("condim", "3")
    return root


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.asarray(values).ravel())


_SIZE_ENTRIES = {"box": 3, "capsule": 2, "sphere": 1}


def write_layout(root: ET.Element, layout: Layout) -> ET.Element:
    """A copy of the MJCF tree with the layout's poses and sizes written into its elements."""
    root = ET.fromstring(ET.tostring(root))
    by_name = {(e.tag, e.get("name")): e for e in root.iter() if e.get("name")}

    def element(tag: str, name: str) -> ET.Element:
        if (tag, name) not in by_name:
            raise MJCFError(f"MJCF template has no <{tag} name='{name}'>")
        return by_name[(tag, name)]

    for name, b in layout.bodies.items():
        e = element("body", name)
        e.set("pos", _fmt(b.pos))
        e.set("quat", _fmt(b.quat))
    for name, g in layout.geoms.items():
        e = element("geom", name)
        n = _SIZE_ENTRIES[e.get("type", "sphere")]
        e.set("pos", _fmt(g.pos))
        e.set("quat", _fmt(g.quat))
        e.set("size", _fmt(np.asarray(g.size)[:n]))
    for name, j in layout.joints.items():
        e = element("joint", name)
        e.set("pos", _fmt(j.pos))
        e.set("axis", _fmt(j.axis))
        e.set("range", _fmt(j.range))
    return root


class MjcfError(ValueError):
    """MuJoCo's compiler refused a model (its message as it gave it)."""


def compile_xml(root: ET.Element) -> mujoco.MjModel:
    """Compile an MJCF tree (its relative paths resolve against mjcf/); MjcfError when MuJoCo
    refuses it."""
    try:
        return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    except ValueError as e:
        raise MjcfError(str(e)) from e


def _ids(mj: mujoco.MjModel, obj: mujoco.mjtObj, names) -> np.ndarray:
    ids = [mujoco.mj_name2id(mj, obj, n) for n in names]
    missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise MJCFError(f"compiled model lacks {obj.name} {missing}")
    return np.asarray(ids, np.int32)


def _rbound(geom_type: np.ndarray, size: jax.Array) -> jax.Array:
    """Bounding-sphere radius per geom, as MuJoCo's compiler computes it; [G, 3] -> [G]."""
    box = jnp.linalg.norm(size, axis=-1)
    capsule = size[:, 0] + size[:, 1]
    sphere = size[:, 0]
    return jnp.where(geom_type == mujoco.mjtGeom.mjGEOM_BOX, box,
                     jnp.where(geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE, capsule, sphere))


@dataclasses.dataclass(frozen=True)
class SceneModel:
    """A compiled topology: the C model (nominal instance), its MJX model, and name -> id maps
    for the elements the layouts write (`blueprint` None for a scene of free objects)."""

    blueprint: Blueprint | None
    tree: ET.Element
    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    body_ids: np.ndarray
    geom_ids: np.ndarray
    joint_ids: np.ndarray
    layout_names: tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]

    def fields(self, layout: Layout) -> ModelFields:
        """Per-instance model fields for one layout (jit/vmap-able)."""
        m = self.mjx_model
        bodies, geoms, joints = self.layout_names

        def written(field, ids, elements, names, attr):
            """The model field with the layout's values at `ids` (unchanged where none)."""
            if not names:
                return field
            return field.at[ids].set(jnp.stack([getattr(elements[n], attr) for n in names]))

        size = written(m.geom_size, self.geom_ids, layout.geoms, geoms, "size")
        types = np.asarray(self.mj_model.geom_type)[self.geom_ids]
        return ModelFields(
            body_pos=written(m.body_pos, self.body_ids, layout.bodies, bodies, "pos"),
            body_quat=written(m.body_quat, self.body_ids, layout.bodies, bodies, "quat"),
            geom_pos=written(m.geom_pos, self.geom_ids, layout.geoms, geoms, "pos"),
            geom_quat=written(m.geom_quat, self.geom_ids, layout.geoms, geoms, "quat"),
            geom_size=size,
            geom_rbound=(m.geom_rbound.at[self.geom_ids].set(_rbound(types, size[self.geom_ids]))
                         if geoms else m.geom_rbound),
            jnt_pos=written(m.jnt_pos, self.joint_ids, layout.joints, joints, "pos"),
            jnt_axis=written(m.jnt_axis, self.joint_ids, layout.joints, joints, "axis"),
            jnt_range=written(m.jnt_range, self.joint_ids, layout.joints, joints, "range"),
        )

    def instance_xml(self, layout: Layout) -> str:
        """The MJCF of one instance (for C MuJoCo, viewers and export)."""
        return ET.tostring(write_layout(self.tree, layout), encoding="unicode")


def mid_params(blueprint: Blueprint | FreeObject) -> Params:
    """The free parameters at the middle of every range (the nominal instance)."""
    return {g: {n: jnp.float32(0.5 * (lo + hi)) for n, (lo, hi) in group.items()}
            for g, group in blueprint.param_ranges.items()}


def merge_layouts(layouts) -> Layout:
    """One layout holding every element of `layouts` (disjoint names)."""
    return Layout(bodies={k: v for lay in layouts for k, v in lay.bodies.items()},
                  geoms={k: v for lay in layouts for k, v in lay.geoms.items()},
                  joints={k: v for lay in layouts for k, v in lay.joints.items()})


def _scene_model(tree: ET.Element, nominal: Layout, blueprint: Blueprint | None,
                 iterations: int, ls_iterations: int, timestep: float) -> SceneModel:
    """Compile `tree` laid out at the nominal instance, with its solver and timestep."""
    mj = compile_xml(write_layout(tree, nominal))
    mj.opt.iterations = iterations
    mj.opt.ls_iterations = ls_iterations
    mj.opt.timestep = timestep
    names = (tuple(nominal.bodies), tuple(nominal.geoms), tuple(nominal.joints))
    return SceneModel(
        blueprint=blueprint,
        tree=tree,
        mj_model=mj,
        mjx_model=mjx.put_model(mj),
        body_ids=_ids(mj, mujoco.mjtObj.mjOBJ_BODY, names[0]),
        geom_ids=_ids(mj, mujoco.mjtObj.mjOBJ_GEOM, names[1]),
        joint_ids=_ids(mj, mujoco.mjtObj.mjOBJ_JOINT, names[2]),
        layout_names=names,
    )


@functools.cache
def build(blueprint: Blueprint, iterations: int = 2, ls_iterations: int = 6,
          timestep: float = 0.01, contacts: str = "minimal") -> SceneModel:
    """Compile the topology of `blueprint` with its mid-range instance as the nominal model,
    with the contact pairs `contacts` names (`with_contacts`)."""
    tree = with_contacts(compose(blueprint.template), contacts)
    return _scene_model(tree, blueprint.layout(mid_params(blueprint)), blueprint, iterations,
                        ls_iterations, timestep)


def collides(mj: mujoco.MjModel, a: str, b: str) -> bool:
    """Whether MuJoCo's contype/conaffinity filter lets the geoms named `a` and `b` collide."""
    ga, gb = _ids(mj, mujoco.mjtObj.mjOBJ_GEOM, (a, b))
    return bool((mj.geom_contype[ga] & mj.geom_conaffinity[gb])
                or (mj.geom_contype[gb] & mj.geom_conaffinity[ga]))


def with_supports(root: ET.Element, names: tuple[str, ...]) -> ET.Element:
    """The tree with the named geoms also holding free objects (conaffinity bit 16: they meet
    the objects' bottom geoms)."""
    root = ET.fromstring(ET.tostring(root))
    geoms = {g.get("name"): g for g in root.iter("geom")}
    missing = [n for n in names if n not in geoms]
    if missing:
        raise MJCFError(f"support geoms {missing} are not in the scene")
    for name in names:
        geom = geoms[name]
        geom.set("conaffinity", str(int(geom.get("conaffinity", "0")) | _SUPPORT_BIT))
        geom.set("condim", "3")
    return root


@functools.cache
def build_free(objects: tuple[FreeObject, ...], iterations: int = SOLVER["solver_iterations"],
               ls_iterations: int = SOLVER["ls_iterations"], timestep: float = 0.01,
               roles: tuple[str, ...] | None = None, fixture: Blueprint | None = None,
               fixture_supports: tuple[str, ...] = (), table: bool = True) -> SceneModel:
    """Compile the table (unless not `table`) and free `objects` (`free_objects_template`,
    `roles` as there) at their mid-range sizes; per-env sizes are `SceneModel.fields` of the
    objects' merged layouts. A `fixture` (an articulated object's blueprint) has its
    `fixture_supports` geoms holding free objects (`with_supports`)."""
    layouts = [o.layout(mid_params(o)) for o in objects]
    templates = [free_objects_template(objects, roles, table=table)]
    if fixture is not None:
        layouts.append(fixture.layout(mid_params(fixture)))
        templates.insert(0, fixture.template)
    tree = with_supports(compose(*templates), fixture_supports)
    return _scene_model(tree, merge_layouts(layouts), fixture, iterations, ls_iterations,
                        timestep)
