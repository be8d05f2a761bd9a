"""Structural blueprints (assets -> articulated object, P_s, P_k) and manipulation blueprints
(grasp set G_set, interaction direction v*) for each concept.

Object frame: z up, the front (the side the robot works from) faces -x; each blueprint's
docstring says where its origin is. The object stands in the world at `pose.{x, y, z}` turned by
`pose.yaw` about z. An object has one or more movable parts (`Blueprint.parts`), each a body on
one joint carrying one grasped asset (`Blueprint.handle`); `Blueprint.target` says which part the
task acts on, and P_s, P_k and G_set are that part's. Every function here is for one instance;
batching is added by the caller with vmap.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import ClassVar

import jax
import jax.numpy as jnp

from sage_jax.concepts import assets
from sage_jax.concepts import transforms as tf
from sage_jax.concepts.assets import GeomPose, Grasps, JointFrame, geom_pose, move_geom
from sage_jax.types import PyTreeNode

Params = dict[str, dict[str, jax.Array]]
RangeTree = Mapping[str, Mapping[str, tuple[float, float]]]

PRISMATIC, REVOLUTE = "prismatic", "revolute"
_IDENTITY = assets.IDENTITY_QUAT
# A handle frame on a front surface facing -x: outward normal -x, bar horizontal (+y_h = -y).
_FRONT_HORIZONTAL = (0.0, 0.0, 0.0, 1.0)  # Rz(π)
# Outward normal -x, bar hanging down (+y_h = -z): columns (-1,0,0), (0,0,-1), (0,-1,0).
_FRONT_VERTICAL = (0.0, 0.0, -math.sqrt(0.5), math.sqrt(0.5))
# On a top surface: outward normal +z, bar along +y (+z_h = -x, toward the robot's side).
_TOP = (math.sqrt(0.5), 0.0, -math.sqrt(0.5), 0.0)  # Ry(-π/2)


class BodyPose(PyTreeNode):
    """A body's pose in its parent frame: pos [3], quat [4]."""

    pos: jax.Array
    quat: jax.Array


class Layout(PyTreeNode):
    """Everything the MJCF template needs for one instance, by element name."""

    bodies: dict[str, BodyPose]
    geoms: dict[str, GeomPose]
    joints: dict[str, JointFrame]


class PartSpec(PyTreeNode):
    """One movable part in the object frame: its body pose, its joint (part frame), the half
    extents of its main panel [3], its geoms (part frame, full element names, handle excluded)
    and its handle frame (part frame)."""

    body: BodyPose
    joint: JointFrame
    extents: jax.Array
    geoms: dict[str, GeomPose]
    mount: BodyPose


class StructuralParams(PyTreeNode):
    """P_s of the target part in the world frame: joint axis (origin [3], unit direction [3]),
    joint range [2], whether the joint is revolute [] bool (else prismatic), the part's pose at
    P_k = 0 (pos [3], quat [4]) and panel half extents [3], and the handle's pose at P_k = 0
    (pos [3], quat [4])."""

    axis_origin: jax.Array
    axis_dir: jax.Array
    joint_range: jax.Array
    revolute: jax.Array
    part_pos: jax.Array
    part_quat: jax.Array
    part_extents: jax.Array
    handle_pos: jax.Array
    handle_quat: jax.Array


class KinematicParams(PyTreeNode):
    """P_k: the joint position of the moving part (m for prismatic, rad for revolute); []."""

    q: jax.Array


def sample_params(key: jax.Array, ranges: RangeTree) -> Params:
    """Free parameters drawn uniformly from `ranges` (group -> name -> (lo, hi))."""
    flat = [(g, n, r) for g, group in ranges.items() for n, r in group.items()]
    lo = jnp.asarray([r[0] for _, _, r in flat], jnp.float32)
    hi = jnp.asarray([r[1] for _, _, r in flat], jnp.float32)
    u = lo + (hi - lo) * jax.random.uniform(key, (len(flat),), jnp.float32)
    out: Params = {g: {} for g in ranges}
    for i, (g, n, _) in enumerate(flat):
        out[g][n] = u[i]
    return out


class ParameterError(ValueError):
    """A free parameter outside what its concept allows, or an unknown one."""


def _box(center, half) -> GeomPose:
    return geom_pose(jnp.stack(center), jnp.stack(half))


def _carcass(width, height, depth, wall) -> dict[str, GeomPose]:
    """The five walls of an open-front box, origin at the bottom of its front face."""
    hw, hh, hd, ht = 0.5 * width, 0.5 * height, 0.5 * depth, 0.5 * wall
    z = 0.0 * hd
    return {
        "carcass_top": _box([hd, z, height - ht], [hd, hw, ht]),
        "carcass_bottom": _box([hd, z, ht], [hd, hw, ht]),
        "carcass_left": _box([hd, -hw + ht, hh], [hd, ht, hh]),
        "carcass_right": _box([hd, hw - ht, hh], [hd, ht, hh]),
        "carcass_back": _box([depth - ht, z, hh], [ht, hw, hh]),
    }


def _tub(width, height, depth, wall) -> dict[str, GeomPose]:
    """The bottom and four walls of an open-top box, origin at the bottom of its front face."""
    hw, hh, hd, ht = 0.5 * width, 0.5 * height, 0.5 * depth, 0.5 * wall
    z = 0.0 * hd
    return {
        "carcass_bottom": _box([hd, z, ht], [hd, hw, ht]),
        "carcass_front": _box([ht, z, hh], [ht, hw, hh]),
        "carcass_back": _box([depth - ht, z, hh], [ht, hw, hh]),
        "carcass_left": _box([hd, -hw + ht, hh], [hd, ht, hh]),
        "carcass_right": _box([hd, hw - ht, hh], [hd, ht, hh]),
    }


def drawer_part(prefix: str, y: jax.Array, z: jax.Array, half_w: jax.Array, half_h: jax.Array,
                depth: jax.Array, thickness: jax.Array, travel: jax.Array) -> PartSpec:
    """A drawer in a front opening centred at (y, z) with half size (half_w, half_h): a front
    panel, an open box behind it `depth` deep, sliding out along -x by up to `travel`; the
    handle frame is on the front's centre."""
    t, zero = thickness, 0.0 * thickness
    gap, board = 0.004, 0.005  # clearance to the carcass; the box's board thickness
    inner_w, inner_h = half_w - gap, half_h - gap
    inner_d = depth - 2 * gap
    front = jnp.stack([0.5 * t, half_w, half_h])
    geoms = {
        "front": _box([-0.5 * t, zero, zero], [front[0], half_w, half_h]),
        "bottom": _box([0.5 * inner_d, zero, -inner_h + board],
                       [0.5 * inner_d, inner_w, board + zero]),
        "left": _box([0.5 * inner_d, -inner_w + board, zero],
                     [0.5 * inner_d, board + zero, inner_h]),
        "right": _box([0.5 * inner_d, inner_w - board, zero],
                      [0.5 * inner_d, board + zero, inner_h]),
        "back": _box([inner_d - board, zero, zero], [board + zero, inner_w, inner_h]),
    }
    return PartSpec(
        body=BodyPose(pos=jnp.stack([zero, y, z]), quat=jnp.asarray(_IDENTITY)),
        joint=_joint(jnp.array([-1.0, 0.0, 0.0]), travel),
        extents=front,
        geoms={f"{prefix}_{k}": g for k, g in geoms.items()},
        mount=BodyPose(pos=jnp.stack([-t, zero, zero]),
                       quat=jnp.asarray(_FRONT_HORIZONTAL, jnp.float32)))


def door_part(prefix: str, y: jax.Array, z: jax.Array, half_w: jax.Array, half_h: jax.Array,
              thickness: jax.Array, side: jax.Array, swing: jax.Array, handle_margin: jax.Array,
              handle_z: jax.Array) -> PartSpec:
    """A door panel over a front opening centred at (y, z) with half size (half_w, half_h),
    hinged on its -y edge (`side` = +1) or its +y edge (-1) and swinging out toward -x by up to
    `swing`; the handle frame (bar hanging down) is `handle_margin` from the free edge, at
    height `handle_z` from the door's centre."""
    t, s, zero = thickness, side, 0.0 * thickness
    extents = jnp.stack([0.5 * t, half_w, half_h])
    return PartSpec(
        body=BodyPose(pos=jnp.stack([zero, y - s * half_w, z]), quat=jnp.asarray(_IDENTITY)),
        # The free edge swings toward -x for a positive angle about s·z.
        joint=_joint(jnp.stack([zero, zero, s]), swing),
        extents=extents,
        geoms={f"{prefix}_panel": geom_pose(jnp.stack([-0.5 * t, s * half_w, zero]), extents)},
        mount=BodyPose(pos=jnp.stack([-t, s * (2 * half_w - handle_margin), handle_z]),
                       quat=jnp.asarray(_FRONT_VERTICAL, jnp.float32)))


def lifted_lid(x: jax.Array, z: jax.Array, half_x: jax.Array, half_y: jax.Array,
               thickness: jax.Array, travel: jax.Array) -> PartSpec:
    """A lid resting on a top at height z, centred at (x, 0), with half size (half_x, half_y),
    lifted straight up (+z) by up to `travel`; the handle frame (a knob) is on the lid's
    centre."""
    zero = 0.0 * z
    extents = jnp.stack([half_x, half_y, 0.5 * thickness])
    return PartSpec(
        body=BodyPose(pos=jnp.stack([x, zero, z]), quat=jnp.asarray(_IDENTITY)),
        joint=_joint(jnp.array([0.0, 0.0, 1.0]), travel),
        extents=extents,
        geoms={"part_lid": geom_pose(jnp.stack([zero, zero, extents[2]]), extents)},
        mount=BodyPose(pos=jnp.stack([zero, zero, thickness]), quat=jnp.asarray(_TOP, jnp.float32)))


def _joint(axis: jax.Array, travel: jax.Array) -> JointFrame:
    """A joint through the part frame's origin with range [0, travel]."""
    return JointFrame(pos=jnp.zeros(3), axis=axis, range=jnp.stack([0.0 * travel, travel]))


def _side(hinge_side: jax.Array) -> jax.Array:
    """+1: hinge on the -y edge; -1: on the +y edge (from a free parameter's sign)."""
    return jnp.where(hinge_side < 0, -1.0, 1.0)


def _select(items, index: jax.Array):
    """items[index] for a list of like pytrees and a traced index."""
    if len(items) == 1:
        return items[0]
    return jax.tree.map(lambda *x: jnp.stack(x)[index], *items)


@dataclasses.dataclass(frozen=True, eq=False)
class Blueprint:
    """A concept's structural + manipulation blueprint.

    `param_ranges` maps group -> name -> (lo, hi): the free parameters and the ranges they are
    drawn from. `template` names the MJCF file in mjcf/ whose element names `layout` fills.
    `parts` names each movable part's body (its joint is `<name>_joint`) with its joint type;
    every part carries a `handle`, whose geoms are named `handle_*` on a part called `part`
    and `<name>_handle_*` otherwise.
    """

    name: str
    template: str
    handle: assets.Asset
    param_ranges: RangeTree
    parts: tuple[tuple[str, str], ...] = (("part", PRISMATIC),)

    # ---- free parameters -------------------------------------------------------------------
    def sample(self, key: jax.Array, ranges: RangeTree | None = None) -> Params:
        """Draw one instance's free parameters uniformly from `ranges` (default: the full ones)."""
        return sample_params(key, self.param_ranges if ranges is None else ranges)

    def narrow(self, overrides: Mapping[str, Mapping[str, object]]) -> RangeTree:
        """The sampling ranges with `overrides` (group -> name -> value or (lo, hi)) applied.

        Raises ParameterError naming the key when it is unknown or leaves the allowed range.
        """
        ranges = {g: dict(group) for g, group in self.param_ranges.items()}
        for g, group in overrides.items():
            if g not in ranges:
                raise ParameterError(
                    f"{self.name}: unknown parameter group '{g}'; allowed: {sorted(ranges)}")
            for n, value in group.items():
                if n not in ranges[g]:
                    raise ParameterError(f"{self.name}: unknown parameter '{g}.{n}'; allowed: "
                                         f"{sorted(ranges[g])}")
                lo, hi = self.param_ranges[g][n]
                new = (value, value) if isinstance(value, int | float) else tuple(value)
                if len(new) != 2 or not (lo <= new[0] <= new[1] <= hi):
                    raise ParameterError(
                        f"{self.name}: parameter '{g}.{n}' = {value} is outside the allowed "
                        f"range [{lo}, {hi}] (give a value or a [lo, hi] pair inside it)")
                ranges[g][n] = (float(new[0]), float(new[1]))
        return ranges

    # ---- structure -------------------------------------------------------------------------
    @property
    def part_names(self) -> tuple[str, ...]:
        """Body names of the movable parts."""
        return tuple(name for name, _ in self.parts)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names of the movable parts."""
        return tuple(f"{name}_joint" for name in self.part_names)

    def target(self, p: Params) -> jax.Array:
        """Index into `parts` of the part the task acts on; [] int32."""
        return jnp.zeros((), jnp.int32)

    def object_pose(self, p: Params) -> BodyPose:
        """World pose of the object frame."""
        pose = p["pose"]
        return BodyPose(pos=jnp.stack([pose["x"], pose["y"], pose["z"]]),
                        quat=tf.yaw_quat(pose["yaw"]))

    def base_geoms(self, p: Params) -> dict[str, GeomPose]:
        """The fixed geoms (object frame); by default an open-front carcass."""
        c = p["carcass"]
        return _carcass(c["width"], c["height"], c["depth"], c["wall"])

    def part_specs(self, p: Params) -> tuple[PartSpec, ...]:
        """Every movable part, in the order of `parts`."""
        raise NotImplementedError

    def handle_params(self, p: Params) -> dict[str, jax.Array]:
        """The handle asset's parameters (its free ones, plus any the blueprint derives)."""
        return p["handle"]

    def _with_handle(self, name: str, spec: PartSpec, p: Params) -> dict[str, GeomPose]:
        """A part's geoms and its handle's, all in the part frame, by element name."""
        prefix = "handle" if name == "part" else f"{name}_handle"
        handle = self.handle.geoms(self.handle_params(p))
        return {**spec.geoms, **{f"{prefix}_{k}" if k else prefix:
                                 move_geom(g, spec.mount.pos, spec.mount.quat)
                                 for k, g in handle.items()}}

    def part_geoms(self, p: Params, index: int) -> dict[str, GeomPose]:
        """Part `index`'s geoms with its handle's (part frame), by element name."""
        return self._with_handle(self.part_names[index], self.part_specs(p)[index], p)

    def geom_type(self, name: str) -> str:
        """The MuJoCo type of a part or handle geom of this blueprint (panels are boxes)."""
        if "handle_" in name:
            return self.handle.geom_types[name.split("handle_", 1)[1]]
        return "box"

    def layout(self, p: Params) -> Layout:
        """All template elements' poses and sizes for these parameters."""
        bodies = {"object": self.object_pose(p)}
        geoms = dict(self.base_geoms(p))
        joints = {}
        for name, joint, spec in zip(self.part_names, self.joint_names, self.part_specs(p),
                                     strict=True):
            bodies[name] = spec.body
            joints[joint] = spec.joint
            geoms.update(self._with_handle(name, spec, p))
        return Layout(bodies=bodies, geoms=geoms, joints=joints)

    def flatten(self, p: Params) -> jax.Array:
        """The free parameters as one vector, in `param_ranges` order; [P]."""
        return jnp.stack([p[g][n] for g, group in self.param_ranges.items() for n in group])

    def unflatten(self, vector: jax.Array) -> Params:
        """The inverse of `flatten`; [P] -> Params."""
        names = [(g, n) for g, group in self.param_ranges.items() for n in group]
        out: Params = {g: {} for g in self.param_ranges}
        for i, (g, n) in enumerate(names):
            out[g][n] = vector[i]
        return out

    def structural_params(self, p: Params) -> StructuralParams:
        """P_s of this instance's target part, in the world frame."""
        obj = self.object_pose(p)
        each = []
        for (_, kind), spec in zip(self.parts, self.part_specs(p), strict=True):
            part_pos, part_quat = tf.compose(obj.pos, obj.quat, spec.body.pos, spec.body.quat)
            handle_pos, handle_quat = tf.compose(part_pos, part_quat, spec.mount.pos,
                                                 spec.mount.quat)
            each.append(StructuralParams(
                axis_origin=part_pos + tf.quat_rotate(part_quat, spec.joint.pos),
                axis_dir=tf.quat_rotate(part_quat, spec.joint.axis),
                joint_range=spec.joint.range,
                revolute=jnp.asarray(kind == REVOLUTE),
                part_pos=part_pos,
                part_quat=part_quat,
                part_extents=spec.extents,
                handle_pos=handle_pos,
                handle_quat=handle_quat,
            ))
        return _select(each, self.target(p))

    # ---- kinematics & manipulation -----------------------------------------------------------
    def part_pose(self, ps: StructuralParams, pk: KinematicParams) -> BodyPose:
        """World pose of the moving part at joint position P_k."""
        return moved_pose(ps, pk, ps.part_pos, ps.part_quat)

    def grasp_set(self, p: Params, ps: StructuralParams, pk: KinematicParams) -> Grasps:
        """G_set in the world frame at P_k: the target part's handle grasps, moved with it."""
        local = self.handle.grasps(self.handle_params(p))
        on_part = _select([local.transform(s.mount.pos, s.mount.quat)
                           for s in self.part_specs(p)], self.target(p))
        part = self.part_pose(ps, pk)
        return on_part.transform(part.pos, part.quat)


def interaction_direction(ps: StructuralParams, point: jax.Array,
                          goal_sign: float | jax.Array = 1.0) -> jax.Array:
    """v*: unit direction in which `point` (on the part) moves along the joint, signed toward the
    goal (+1 increasing P_k, -1 decreasing): the slide axis for a prismatic joint, the tangent
    axis × (point − origin) for a revolute one; [3] -> [3] (zero on a hinge axis)."""
    v = jnp.where(ps.revolute, jnp.cross(ps.axis_dir, point - ps.axis_origin), ps.axis_dir)
    norm_sq = jnp.sum(v * v)
    safe = norm_sq > 1e-12
    return goal_sign * v * jnp.where(safe, jax.lax.rsqrt(jnp.where(safe, norm_sq, 1.0)), 0.0)


def moved_pose(ps: StructuralParams, pk: KinematicParams, pos: jax.Array,
               quat: jax.Array) -> BodyPose:
    """World pose of a point/frame rigidly attached to the part (given at P_k = 0) at P_k."""
    rot = tf.axis_angle_quat(ps.axis_dir, pk.q)
    hinged = BodyPose(pos=ps.axis_origin + tf.quat_rotate(rot, pos - ps.axis_origin),
                      quat=tf.quat_mul(rot, quat))
    slid = BodyPose(pos=pos + pk.q * ps.axis_dir, quat=quat)
    return jax.tree.map(lambda a, b: jnp.where(ps.revolute, a, b), hinged, slid)


_CARCASS = {"wall": (0.012, 0.02)}
POSE_RANGES = {"x": (0.36, 0.46), "y": (-0.12, 0.12), "z": (0.12, 0.24), "yaw": (-0.35, 0.35)}


@dataclasses.dataclass(frozen=True, eq=False)
class PrismaticDrawer(Blueprint):
    """A carcass with one drawer on a slide (opening along the object's -x) and a bar handle.
    Origin: the bottom of the carcass's front face."""

    name: str = "prismatic_drawer"
    template: str = "prismatic_drawer"
    handle: assets.Asset = dataclasses.field(default_factory=assets.BarHandle)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.35, 0.60), "height": (0.16, 0.30), "depth": (0.35, 0.50),
                    **_CARCASS},
        "front": {"thickness": (0.015, 0.025)},
        "joint": assets.SLIDE_TRACK.param_ranges,
        "handle": assets.BarHandle().param_ranges,
        "pose": POSE_RANGES,
    })

    def part_specs(self, p):
        c = p["carcass"]
        return (drawer_part("part", 0.0 * c["width"], 0.5 * c["height"],
                            0.5 * c["width"] - c["wall"], 0.5 * c["height"] - c["wall"],
                            c["depth"] - c["wall"], p["front"]["thickness"],
                            p["joint"]["range"]),)


@dataclasses.dataclass(frozen=True, eq=False)
class RevoluteDoor(Blueprint):
    """A carcass closed by a door on a vertical hinge at one side, with an L-handle near the
    free edge. `joint.hinge_side` < 0 hinges it on the object's +y side, otherwise on -y.
    Origin: the bottom of the carcass's front face."""

    name: str = "revolute_door"
    template: str = "revolute_door"
    handle: assets.Asset = dataclasses.field(default_factory=assets.LHandle)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.30, 0.45), "height": (0.30, 0.45), "depth": (0.30, 0.45),
                    **_CARCASS},
        "front": {"thickness": (0.015, 0.025), "handle_margin": (0.04, 0.06)},
        "joint": {**assets.HINGE.param_ranges, "hinge_side": (-1.0, 1.0)},
        "handle": assets.LHandle().param_ranges,
        "pose": POSE_RANGES,
    })
    parts: tuple[tuple[str, str], ...] = (("part", REVOLUTE),)

    def part_specs(self, p):
        c, f = p["carcass"], p["front"]
        return (door_part("part", 0.0 * c["width"], 0.5 * c["height"], 0.5 * c["width"],
                          0.5 * c["height"], f["thickness"], _side(p["joint"]["hinge_side"]),
                          p["joint"]["range"], f["handle_margin"],
                          0.5 * p["handle"]["length"]),)


@dataclasses.dataclass(frozen=True, eq=False)
class Microwave(Blueprint):
    """A wide, low carcass: a door hinged on its +y edge (the robot's left) over all of the front
    but a control panel on the -y side, with a vertical bar handle near the free edge.
    Origin: the bottom of the carcass's front face."""

    name: str = "microwave"
    template: str = "microwave"
    handle: assets.Asset = dataclasses.field(default_factory=assets.BarHandle)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.42, 0.55), "height": (0.26, 0.34), "depth": (0.32, 0.42),
                    "panel": (0.08, 0.12), **_CARCASS},
        "front": {"thickness": (0.015, 0.022), "handle_margin": (0.035, 0.05)},
        "joint": assets.HINGE.param_ranges,
        "handle": {"length": (0.10, 0.16), "radius": (0.008, 0.011),
                   "standoff": (0.035, 0.05)},
        "pose": POSE_RANGES,
    })
    parts: tuple[tuple[str, str], ...] = (("part", REVOLUTE),)

    def base_geoms(self, p):
        c, t = p["carcass"], p["front"]["thickness"]
        panel = _box([-0.5 * t, -0.5 * c["width"] + 0.5 * c["panel"], 0.5 * c["height"]],
                     [0.5 * t, 0.5 * c["panel"], 0.5 * c["height"]])
        return {**super().base_geoms(p), "carcass_panel": panel}

    def part_specs(self, p):
        c, f = p["carcass"], p["front"]
        return (door_part("part", 0.5 * c["panel"], 0.5 * c["height"],
                          0.5 * (c["width"] - c["panel"]), 0.5 * c["height"], f["thickness"],
                          jnp.float32(-1.0), p["joint"]["range"], f["handle_margin"],
                          0.0 * c["height"]),)


# The laptop base's notch under the lid's front edge, where the lid is pinched: its depth, and
# how far it reaches either side past the outermost grasp (a finger's half width, 12 mm, and
# 8 mm to spare), in m. A finger is 40 mm long and closes 12–16 mm in from the lid's edge,
# which overhangs the base by 4–12 mm: without the notch the lower finger meets the base.
LAPTOP_NOTCH_DEPTH = 0.045
LAPTOP_NOTCH_PAST_GRASP = 0.02


@dataclasses.dataclass(frozen=True, eq=False)
class Laptop(Blueprint):
    """A flat base with a lid hinged along the base's back edge (about +y), lying closed on it;
    opening lifts the lid's front edge, pinched over a notch in the base's front
    (LAPTOP_NOTCH_*). Origin: the bottom of the base's front face."""

    name: str = "laptop"
    template: str = "laptop"
    handle: assets.Asset = dataclasses.field(default_factory=assets.EdgeGrip)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.28, 0.36), "depth": (0.19, 0.25), "height": (0.012, 0.02)},
        "lid": {"thickness": (0.006, 0.010), "overhang": (0.004, 0.012)},
        "joint": assets.LID_HINGE.param_ranges,
        "handle": assets.EdgeGrip().param_ranges,
        "pose": POSE_RANGES,
    })
    parts: tuple[tuple[str, str], ...] = (("part", REVOLUTE),)

    def base_geoms(self, p):
        """The base behind the notch, and either side of it."""
        c = p["carcass"]
        reach = max(abs(a) for a in assets.EDGE_GRASPS_ALONG) * self.handle_params(p)["span"]
        notch_half, notch_depth = reach + LAPTOP_NOTCH_PAST_GRASP, LAPTOP_NOTCH_DEPTH
        hz = 0.5 * c["height"]
        back = 0.5 * (c["depth"] - notch_depth)
        side = 0.5 * (0.5 * c["width"] - notch_half)
        front = 0.5 * notch_depth + 0.0 * hz
        return {"carcass_base": _box([notch_depth + back, 0.0 * hz, hz],
                                     [back, 0.5 * c["width"], hz]),
                "carcass_left": _box([front, notch_half + side, hz], [front, side, hz]),
                "carcass_right": _box([front, -notch_half - side, hz], [front, side, hz])}

    def handle_params(self, p):
        return {**p["handle"], "span": 0.5 * p["carcass"]["width"]}

    def part_specs(self, p):
        c, lid = p["carcass"], p["lid"]
        zero = 0.0 * c["width"]
        length = c["depth"] + lid["overhang"]
        extents = jnp.stack([0.5 * length, 0.5 * c["width"], 0.5 * lid["thickness"]])
        return (PartSpec(
            body=BodyPose(pos=jnp.stack([c["depth"], zero, c["height"]]),
                          quat=jnp.asarray(_IDENTITY)),
            # A positive angle about +y lifts the front edge (which lies toward -x).
            joint=_joint(jnp.array([0.0, 1.0, 0.0]), p["joint"]["range"]),
            extents=extents,
            geoms={"part_lid": geom_pose(jnp.stack([-0.5 * length, zero, extents[2]]),
                                         extents)},
            mount=BodyPose(pos=jnp.stack([-length, zero, extents[2]]),
                           quat=jnp.asarray(_FRONT_HORIZONTAL, jnp.float32))),)


# The gap [m] between a moving part and the fixed geom it moves over (a window's sash and its
# frame, a faucet's hub and its column): flush, full contacts make them rub.
PART_CLEARANCE = 0.002


@dataclasses.dataclass(frozen=True, eq=False)
class Faucet(Blueprint):
    """A column on a base plate with a spout toward the front, and a lever on top pivoting
    about the vertical; the lever points at the robot and is turned sideways. Origin: the centre
    of the base plate's bottom."""

    name: str = "faucet"
    template: str = "faucet"
    handle: assets.Asset = dataclasses.field(default_factory=assets.Lever)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"height": (0.16, 0.24), "column": (0.02, 0.03), "plate": (0.04, 0.06),
                    "spout": (0.10, 0.15)},
        "joint": assets.PIVOT.param_ranges,
        "handle": assets.Lever().param_ranges,
        "pose": POSE_RANGES,
    })
    parts: tuple[tuple[str, str], ...] = (("part", REVOLUTE),)

    def base_geoms(self, p):
        c = p["carcass"]
        plate, col, h, spout = c["plate"], c["column"], c["height"], c["spout"]
        z = 0.0 * h
        return {
            "carcass_plate": _box([z, z, z + 0.005], [plate, plate, z + 0.005]),
            "carcass_column": _box([z, z, 0.5 * h], [col, col, 0.5 * h]),
            "carcass_spout": _box([-col - 0.5 * spout, z, 0.6 * h], [0.5 * spout, z + 0.012,
                                                                     z + 0.012]),
        }

    def part_specs(self, p):
        c = p["carcass"]
        col, z = c["column"], 0.0 * c["height"]
        hub = jnp.stack([0.8 * col, 0.8 * col, z + 0.012])
        return (PartSpec(
            # The hub PART_CLEARANCE over the column's top face.
            body=BodyPose(pos=jnp.stack([z, z, c["height"] + PART_CLEARANCE]),
                          quat=jnp.asarray(_IDENTITY)),
            joint=_joint(jnp.array([0.0, 0.0, 1.0]), p["joint"]["range"]),
            extents=jnp.stack([0.5 * p["handle"]["length"], p["handle"]["radius"],
                               p["handle"]["radius"]]),
            geoms={"part_hub": geom_pose(jnp.stack([z, z, hub[2]]), hub)},
            mount=BodyPose(pos=jnp.stack([z, z, hub[2]]),
                           quat=jnp.asarray(_FRONT_HORIZONTAL, jnp.float32))),)


@dataclasses.dataclass(frozen=True, eq=False)
class SlidingWindow(Blueprint):
    """A window frame (four members around an opening) with a fixed pane in the opening's
    upper half and a sash over its lower half, in front of the frame, raised straight up (+z)
    by a bar handle on its bottom rail. Origin: the bottom of the frame's front face."""

    name: str = "sliding_window"
    template: str = "sliding_window"
    handle: assets.Asset = dataclasses.field(default_factory=assets.BarHandle)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.32, 0.46), "height": (0.36, 0.48), "depth": (0.04, 0.06),
                    "wall": (0.02, 0.03)},
        "sash": {"thickness": (0.015, 0.025), "handle_margin": (0.03, 0.045)},
        "joint": assets.SASH.param_ranges,
        "handle": {"length": (0.08, 0.14), "radius": (0.008, 0.011),
                   "standoff": (0.035, 0.05)},
        "pose": POSE_RANGES,
    })

    def _opening(self, p: Params) -> tuple[jax.Array, jax.Array]:
        """Half width and half height of the frame's opening."""
        c = p["carcass"]
        return 0.5 * c["width"] - c["wall"], 0.5 * c["height"] - c["wall"]

    def base_geoms(self, p):
        c = p["carcass"]
        open_w, open_h = self._opening(p)
        frame = _carcass(c["width"], c["height"], c["depth"], c["wall"])
        del frame["carcass_back"]
        z = 0.0 * open_w
        pane = _box([0.5 * c["depth"], z, c["wall"] + 1.5 * open_h],
                    [z + 0.003, open_w, 0.5 * open_h])
        return {**frame, "carcass_pane": pane}

    def part_specs(self, p):
        c, sash = p["carcass"], p["sash"]
        open_w, open_h = self._opening(p)
        t, z = sash["thickness"], 0.0 * open_w
        extents = jnp.stack([0.5 * t, open_w, 0.5 * open_h])
        return (PartSpec(
            # The sash's back face PART_CLEARANCE in front of the frame's front plane, over the
            # opening's lower half.
            body=BodyPose(pos=jnp.stack([z - PART_CLEARANCE, z, c["wall"] + 0.5 * open_h]),
                          quat=jnp.asarray(_IDENTITY)),
            joint=_joint(jnp.array([0.0, 0.0, 1.0]), p["joint"]["range"]),
            extents=extents,
            geoms={"part_sash": geom_pose(jnp.stack([-0.5 * t, z, z]), extents)},
            mount=BodyPose(pos=jnp.stack([-t, z, -0.5 * open_h + sash["handle_margin"]]),
                           quat=jnp.asarray(_FRONT_HORIZONTAL, jnp.float32))),)


@dataclasses.dataclass(frozen=True, eq=False)
class KitchenPot(Blueprint):
    """An open pot with a lid on top, lifted straight up (+z) by a loop knob. Origin: the bottom
    of the pot's front face. With minimal contacts only the knob collides with the fingers,
    not the lid."""

    name: str = "kitchen_pot"
    template: str = "kitchen_pot"
    handle: assets.Asset = dataclasses.field(default_factory=assets.LoopKnob)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.20, 0.30), "height": (0.10, 0.16), "depth": (0.20, 0.30),
                    "wall": (0.006, 0.01)},
        "lid": {"thickness": (0.006, 0.01), "lip": (0.005, 0.012)},
        "joint": assets.LIFT.param_ranges,
        "handle": assets.LoopKnob().param_ranges,
        "pose": POSE_RANGES,
    })

    def base_geoms(self, p):
        c = p["carcass"]
        return _tub(c["width"], c["height"], c["depth"], c["wall"])

    def part_specs(self, p):
        c, lid = p["carcass"], p["lid"]
        return (lifted_lid(0.5 * c["depth"], c["height"], 0.5 * c["depth"] + lid["lip"],
                           0.5 * c["width"] + lid["lip"], lid["thickness"], p["joint"]["range"]),)


@dataclasses.dataclass(frozen=True, eq=False)
class Kettle(Blueprint):
    """A closed kettle body with a spout on its +y side and a grip on its -y side; a small lid
    on its top, `lid.offset` behind the top's centre, lifted straight up (+z) by a loop knob.
    Origin: the bottom of the body's front face."""

    name: str = "kettle"
    template: str = "kettle"
    handle: assets.Asset = dataclasses.field(default_factory=assets.LoopKnob)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.18, 0.24), "height": (0.16, 0.24), "depth": (0.18, 0.24)},
        "lid": {"half": (0.055, 0.075), "thickness": (0.006, 0.01), "offset": (0.0, 0.015)},
        "joint": assets.LIFT.param_ranges,
        "handle": {"length": (0.05, 0.08), "radius": (0.007, 0.010),
                   "standoff": (0.032, 0.042)},
        "pose": POSE_RANGES,
    })

    def base_geoms(self, p):
        c = p["carcass"]
        w, h, d = c["width"], c["height"], c["depth"]
        z = 0.0 * h
        return {
            "carcass_body": _box([0.5 * d, z, 0.5 * h], [0.5 * d, 0.5 * w, 0.5 * h]),
            # Below the lid's height, so a level approach to the knob passes over both.
            "carcass_spout": _box([0.5 * d, 0.5 * w + 0.03, 0.55 * h], [z + 0.012, z + 0.03,
                                                                         z + 0.012]),
            "carcass_grip": _box([0.5 * d, -0.5 * w - 0.01, 0.5 * h], [z + 0.01, z + 0.01,
                                                                         0.3 * h]),
        }

    def part_specs(self, p):
        c, lid = p["carcass"], p["lid"]
        return (lifted_lid(0.5 * c["depth"] + lid["offset"], c["height"], lid["half"],
                           lid["half"], lid["thickness"], p["joint"]["range"]),)


@dataclasses.dataclass(frozen=True, eq=False)
class Bucket(Blueprint):
    """An open bucket whose arc handle pivots about +y at the rim's middle; the handle lies
    folded toward the front and is swung up. Origin: the bottom of the bucket's front face."""

    name: str = "bucket"
    template: str = "bucket"
    handle: assets.Asset = dataclasses.field(default_factory=assets.ArcHandle)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.22, 0.30), "height": (0.18, 0.26), "depth": (0.22, 0.30),
                    "wall": (0.006, 0.01)},
        "joint": assets.HANDLE_HINGE.param_ranges,
        "handle": assets.ArcHandle().param_ranges,
        "pose": POSE_RANGES,
    })
    parts: tuple[tuple[str, str], ...] = (("part", REVOLUTE),)

    def base_geoms(self, p):
        c = p["carcass"]
        return _tub(c["width"], c["height"], c["depth"], c["wall"])

    def handle_params(self, p):
        c = p["carcass"]
        return {**p["handle"], "arm": 0.5 * c["depth"] + p["handle"]["reach"],
                "span": 0.5 * c["width"] + 0.01}

    def part_specs(self, p):
        c, hp = p["carcass"], self.handle_params(p)
        z = 0.0 * c["height"]
        return (PartSpec(
            body=BodyPose(pos=jnp.stack([0.5 * c["depth"], z, c["height"]]),
                          quat=jnp.asarray(_IDENTITY)),
            # A positive angle about +y lifts the bar (which lies toward -x).
            joint=_joint(jnp.array([0.0, 1.0, 0.0]), p["joint"]["range"]),
            extents=jnp.stack([0.5 * hp["arm"], hp["span"], hp["radius"]]),
            geoms={},
            mount=BodyPose(pos=jnp.zeros(3), quat=jnp.asarray(_FRONT_HORIZONTAL, jnp.float32))),)


# A cabinet front's panels and bar handles (storage_furniture, wardrobe).
_CABINET_FRONT = {"thickness": (0.015, 0.022), "handle_margin": (0.04, 0.06)}
_CABINET_HANDLE = {"length": (0.08, 0.12), "radius": (0.008, 0.011), "standoff": (0.035, 0.05)}


@dataclasses.dataclass(frozen=True, eq=False)
class _Cabinet(Blueprint):
    """A carcass with several parts, of which `target.part` picks the one the task acts on, and
    boards across its inside at `boards` (geom name, height as a fraction of the carcass's)."""

    boards: ClassVar[tuple[tuple[str, float], ...]] = ()

    def target(self, p):
        """The part `target.part` picks (its integer part, clipped to the parts); [] int32."""
        return jnp.clip(jnp.floor(p["target"]["part"]), 0, len(self.parts) - 1).astype(
            jnp.int32)

    def base_geoms(self, p):
        c = p["carcass"]
        hd, w, h, wall = 0.5 * c["depth"], c["width"], c["height"], c["wall"]
        board = [hd, 0.5 * w - wall, 0.5 * wall]
        return {**super().base_geoms(p),
                **{name: _box([hd, 0.0 * w, height * h], board) for name, height in self.boards}}


@dataclasses.dataclass(frozen=True, eq=False)
class StorageFurniture(_Cabinet):
    """A cabinet: two drawers stacked in its upper half, a door over its lower half (hinged on
    the side `joint.hinge_side` picks), bar handles on all three. `target.part` picks the part
    the task acts on (its integer part: 0 upper drawer, 1 lower drawer, 2 door). Origin: the
    bottom of the carcass's front face."""

    name: str = "storage_furniture"
    template: str = "storage_furniture"
    handle: assets.Asset = dataclasses.field(default_factory=assets.BarHandle)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.42, 0.56), "height": (0.40, 0.52), "depth": (0.34, 0.44),
                    **_CARCASS},
        "front": dict(_CABINET_FRONT),
        "joint": {"slide": (0.18, 0.26), "hinge": assets.HINGE.param_ranges["range"],
                  "hinge_side": (-1.0, 1.0)},
        "handle": dict(_CABINET_HANDLE),
        "target": {"part": (0.0, 3.0)},
        "pose": POSE_RANGES,
    })
    parts: tuple[tuple[str, str], ...] = (
        ("upper_drawer", PRISMATIC), ("lower_drawer", PRISMATIC), ("door", REVOLUTE))
    boards: ClassVar[tuple[tuple[str, float], ...]] = (
        ("carcass_shelf", 0.5), ("carcass_rail", 0.75))

    def part_specs(self, p):
        c, f, j = p["carcass"], p["front"], p["joint"]
        w, h, wall, t = c["width"], c["height"], c["wall"], f["thickness"]
        half_w = 0.5 * w - wall
        half_h = 0.125 * h - wall
        depth = c["depth"] - wall
        zero = 0.0 * w
        return (
            drawer_part("upper_drawer", zero, 0.875 * h, half_w, half_h, depth, t, j["slide"]),
            drawer_part("lower_drawer", zero, 0.625 * h, half_w, half_h, depth, t, j["slide"]),
            door_part("door", zero, 0.25 * h, 0.5 * w, 0.25 * h, t, _side(j["hinge_side"]),
                      j["hinge"], f["handle_margin"], zero),
        )


@dataclasses.dataclass(frozen=True, eq=False)
class Wardrobe(_Cabinet):
    """A cabinet closed by two doors side by side over its upper part, each hinged on its outer
    edge so they open away from each other, above a drawer across its bottom; bar handles by
    the doors' meeting edges and on the drawer. `target.part` picks the part the task acts on
    (0 left door, on the object's +y side; 1 right door; 2 drawer). Origin: the bottom of the
    carcass's front face."""

    name: str = "wardrobe"
    template: str = "wardrobe"
    handle: assets.Asset = dataclasses.field(default_factory=assets.BarHandle)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.48, 0.58), "height": (0.42, 0.52), "depth": (0.34, 0.42),
                    **_CARCASS},
        "front": dict(_CABINET_FRONT),
        "joint": {"slide": (0.16, 0.24), "hinge": assets.HINGE.param_ranges["range"]},
        "handle": dict(_CABINET_HANDLE),
        "target": {"part": (0.0, 3.0)},
        "pose": POSE_RANGES,
    })
    parts: tuple[tuple[str, str], ...] = (
        ("left_door", REVOLUTE), ("right_door", REVOLUTE), ("drawer", PRISMATIC))
    boards: ClassVar[tuple[tuple[str, float], ...]] = (("carcass_shelf", 0.3),)

    def part_specs(self, p):
        c, f, j = p["carcass"], p["front"], p["joint"]
        w, h, wall, t = c["width"], c["height"], c["wall"], f["thickness"]
        door_z, door_half_h = 0.65 * h, 0.35 * h

        def door(prefix, side):  # side +1: hinged on its -y edge (the right door)
            return door_part(prefix, -side * 0.25 * w, door_z, 0.25 * w, door_half_h, t,
                             jnp.asarray(side), j["hinge"], f["handle_margin"], 0.0 * w)

        return (
            door("left_door", -1.0),
            door("right_door", 1.0),
            drawer_part("drawer", 0.0 * w, 0.15 * h, 0.5 * w - wall, 0.15 * h - wall,
                        c["depth"] - wall, t, j["slide"]),
        )
