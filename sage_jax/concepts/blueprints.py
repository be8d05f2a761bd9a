"""Structural blueprints (assets -> articulated object, P_s, P_k) and manipulation blueprints
(grasp set G_set, interaction direction v*) for each concept.

Object frame: origin at the bottom of the carcass's front face, +x into the carcass (the front
faces -x), z up. The object stands in the world at `pose.{x, y, z}` turned by `pose.yaw` about z.
Every function here is for one instance; batching is added by the caller with vmap.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp

from sage_jax.concepts import assets
from sage_jax.concepts import transforms as tf
from sage_jax.concepts.assets import GeomPose, Grasps, JointFrame, geom_pose, move_geom
from sage_jax.types import PyTreeNode, static_field

Params = dict[str, dict[str, jax.Array]]
RangeTree = Mapping[str, Mapping[str, tuple[float, float]]]

PRISMATIC, REVOLUTE = "prismatic", "revolute"
# A handle frame on a front surface facing -x: outward normal -x, bar horizontal (+y_h = -y).
_FRONT_HORIZONTAL = (0.0, 0.0, 0.0, 1.0)  # Rz(π)
# Outward normal -x, bar hanging down (+y_h = -z): columns (-1,0,0), (0,0,-1), (0,-1,0).
_FRONT_VERTICAL = (0.0, 0.0, -math.sqrt(0.5), math.sqrt(0.5))


class BodyPose(PyTreeNode):
    """A body's pose in its parent frame: pos [3], quat [4]."""

    pos: jax.Array
    quat: jax.Array


class Layout(PyTreeNode):
    """Everything the MJCF template needs for one instance, by element name."""

    bodies: dict[str, BodyPose]
    geoms: dict[str, GeomPose]
    joints: dict[str, JointFrame]


class StructuralParams(PyTreeNode):
    """P_s in the world frame: joint axis (origin [3], unit direction [3]), joint range [2],
    the moving part's pose at P_k = 0 (pos [3], quat [4]) and half extents [3], and the
    handle's pose at P_k = 0 (pos [3], quat [4])."""

    axis_origin: jax.Array
    axis_dir: jax.Array
    joint_range: jax.Array
    part_pos: jax.Array
    part_quat: jax.Array
    part_extents: jax.Array
    handle_pos: jax.Array
    handle_quat: jax.Array
    joint_type: str = static_field(default=PRISMATIC)


class KinematicParams(PyTreeNode):
    """P_k: the joint position of the moving part (m for prismatic, rad for revolute); []."""

    q: jax.Array


class ParameterError(ValueError):
    """A free parameter outside what its concept allows, or an unknown one."""


def _carcass(width, height, depth, wall) -> dict[str, GeomPose]:
    """The five walls of an open-front box (object frame)."""
    hw, hh, hd, ht = 0.5 * width, 0.5 * height, 0.5 * depth, 0.5 * wall
    return {
        "carcass_top": geom_pose(jnp.stack([hd, 0.0 * hd, height - ht]), jnp.stack([hd, hw, ht])),
        "carcass_bottom": geom_pose(jnp.stack([hd, 0.0 * hd, ht]), jnp.stack([hd, hw, ht])),
        "carcass_left": geom_pose(jnp.stack([hd, -hw + ht, hh]), jnp.stack([hd, ht, hh])),
        "carcass_right": geom_pose(jnp.stack([hd, hw - ht, hh]), jnp.stack([hd, ht, hh])),
        "carcass_back": geom_pose(jnp.stack([depth - ht, 0.0 * hd, hh]), jnp.stack([ht, hw, hh])),
    }


def _prefixed(prefix: str, geoms: dict[str, GeomPose]) -> dict[str, GeomPose]:
    """Template element names: prefix + '_' + suffix (or the prefix alone)."""
    return {f"{prefix}_{k}" if k else prefix: v for k, v in geoms.items()}


@dataclasses.dataclass(frozen=True, eq=False)
class Blueprint:
    """A concept's structural + manipulation blueprint.

    `param_ranges` maps group -> name -> (lo, hi): the free parameters and the ranges they are
    drawn from. `template` names the MJCF file in mjcf/ whose element names `layout` fills.
    """

    name: str
    template: str
    joint_type: str
    handle: assets.Asset
    param_ranges: RangeTree

    # ---- free parameters -------------------------------------------------------------------
    def sample(self, key: jax.Array, ranges: RangeTree | None = None) -> Params:
        """Draw one instance's free parameters uniformly from `ranges` (default: the full ones)."""
        ranges = self.param_ranges if ranges is None else ranges
        flat = [(g, n, r) for g, group in ranges.items() for n, r in group.items()]
        lo = jnp.asarray([r[0] for _, _, r in flat], jnp.float32)
        hi = jnp.asarray([r[1] for _, _, r in flat], jnp.float32)
        u = lo + (hi - lo) * jax.random.uniform(key, (len(flat),), jnp.float32)
        out: Params = {g: {} for g in ranges}
        for i, (g, n, _) in enumerate(flat):
            out[g][n] = u[i]
        return out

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
    def object_pose(self, p: Params) -> BodyPose:
        """World pose of the object (carcass) frame."""
        pose = p["pose"]
        return BodyPose(pos=jnp.stack([pose["x"], pose["y"], pose["z"]]),
                        quat=tf.yaw_quat(pose["yaw"]))

    def part_frame(self, p: Params) -> tuple[BodyPose, JointFrame, jax.Array]:
        """The moving part's body pose (object frame), its joint, and its panel half extents."""
        raise NotImplementedError

    def part_geoms(self, p: Params) -> dict[str, GeomPose]:
        """The moving part's geoms (part frame), handle excluded."""
        raise NotImplementedError

    def handle_mount(self, p: Params) -> BodyPose:
        """The handle frame's pose in the part frame."""
        raise NotImplementedError

    def layout(self, p: Params) -> Layout:
        """All template elements' poses and sizes for these parameters."""
        c = p["carcass"]
        part, joint, _ = self.part_frame(p)
        mount = self.handle_mount(p)
        handle = {k: move_geom(g, mount.pos, mount.quat)
                  for k, g in self.handle.geoms(p["handle"]).items()}
        geoms = {
            **_carcass(c["width"], c["height"], c["depth"], c["wall"]),
            **self.part_geoms(p),
            **_prefixed("handle", handle),
        }
        return Layout(bodies={"object": self.object_pose(p), "part": part},
                      geoms=geoms, joints={"part_joint": joint})

    def structural_params(self, p: Params) -> StructuralParams:
        """P_s of this instance, in the world frame."""
        obj = self.object_pose(p)
        part, joint, extents = self.part_frame(p)
        part_pos, part_quat = tf.compose(obj.pos, obj.quat, part.pos, part.quat)
        origin = part_pos + tf.quat_rotate(part_quat, joint.pos)
        mount = self.handle_mount(p)
        handle_pos, handle_quat = tf.compose(part_pos, part_quat, mount.pos, mount.quat)
        return StructuralParams(
            axis_origin=origin,
            axis_dir=tf.quat_rotate(part_quat, joint.axis),
            joint_range=joint.range,
            part_pos=part_pos,
            part_quat=part_quat,
            part_extents=extents,
            handle_pos=handle_pos,
            handle_quat=handle_quat,
            joint_type=self.joint_type,
        )

    # ---- kinematics & manipulation -----------------------------------------------------------
    def part_pose(self, ps: StructuralParams, pk: KinematicParams) -> BodyPose:
        """World pose of the moving part at joint position P_k."""
        return moved_pose(ps, pk, ps.part_pos, ps.part_quat)

    def grasp_set(self, p: Params, ps: StructuralParams, pk: KinematicParams) -> Grasps:
        """G_set in the world frame at P_k: the handle's affordance grasps, moved with the part."""
        mount = self.handle_mount(p)
        part = self.part_pose(ps, pk)
        return self.handle.grasps(p["handle"]).transform(mount.pos, mount.quat).transform(
            part.pos, part.quat)


def interaction_direction(ps: StructuralParams, point: jax.Array,
                          goal_sign: float | jax.Array = 1.0) -> jax.Array:
    """v*: unit direction in which `point` (on the part) moves along the joint, signed toward the
    goal (+1 increasing P_k, -1 decreasing): the slide axis for a prismatic joint, the tangent
    axis × (point − origin) for a revolute one; [3] -> [3] (zero on a hinge axis)."""
    if ps.joint_type == PRISMATIC:
        v = ps.axis_dir
    else:
        v = jnp.cross(ps.axis_dir, point - ps.axis_origin)
    norm_sq = jnp.sum(v * v)
    safe = norm_sq > 1e-12
    return goal_sign * v * jnp.where(safe, jax.lax.rsqrt(jnp.where(safe, norm_sq, 1.0)), 0.0)


def moved_pose(ps: StructuralParams, pk: KinematicParams, pos: jax.Array,
               quat: jax.Array) -> BodyPose:
    """World pose of a point/frame rigidly attached to the part (given at P_k = 0) at P_k."""
    if ps.joint_type == PRISMATIC:
        return BodyPose(pos=pos + pk.q * ps.axis_dir, quat=quat)
    rot = tf.axis_angle_quat(ps.axis_dir, pk.q)
    return BodyPose(pos=ps.axis_origin + tf.quat_rotate(rot, pos - ps.axis_origin),
                    quat=tf.quat_mul(rot, quat))


_CARCASS = {"wall": (0.012, 0.02)}
_POSE = {"x": (0.36, 0.46), "y": (-0.12, 0.12), "z": (0.12, 0.24), "yaw": (-0.35, 0.35)}


@dataclasses.dataclass(frozen=True, eq=False)
class PrismaticDrawer(Blueprint):
    """A carcass with one drawer on a slide (opening along the object's -x) and a bar handle."""

    name: str = "prismatic_drawer"
    template: str = "prismatic_drawer"
    joint_type: str = PRISMATIC
    handle: assets.Asset = dataclasses.field(default_factory=assets.BarHandle)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.35, 0.60), "height": (0.16, 0.30), "depth": (0.35, 0.50),
                    **_CARCASS},
        "front": {"thickness": (0.015, 0.025)},
        "joint": assets.SLIDE_TRACK.param_ranges,
        "handle": assets.BarHandle().param_ranges,
        "pose": _POSE,
    })

    def part_frame(self, p):
        c, t = p["carcass"], p["front"]["thickness"]
        body = BodyPose(pos=jnp.stack([0.0 * t, 0.0 * t, 0.5 * c["height"]]),
                        quat=jnp.asarray(assets.IDENTITY_QUAT))
        joint = assets.JointAsset.joint(jnp.zeros(3), jnp.array([-1.0, 0.0, 0.0]), p["joint"])
        extents = jnp.stack([0.5 * t, 0.5 * c["width"] - c["wall"], 0.5 * c["height"] - c["wall"]])
        return body, joint, extents

    def part_geoms(self, p):
        c, t = p["carcass"], p["front"]["thickness"]
        _, _, front = self.part_frame(p)
        gap = 0.004  # clearance between the drawer box and the carcass
        inner_w = front[1] - gap
        inner_h = front[2] - gap
        depth = c["depth"] - c["wall"] - 2 * gap
        board = 0.005
        zero = 0.0 * t
        return {
            "part_front": geom_pose(jnp.stack([-0.5 * t, zero, zero]), front),
            "part_bottom": geom_pose(jnp.stack([0.5 * depth, zero, -inner_h + board]),
                                     jnp.stack([0.5 * depth, inner_w, board + zero])),
            "part_left": geom_pose(jnp.stack([0.5 * depth, -inner_w + board, zero]),
                                   jnp.stack([0.5 * depth, board + zero, inner_h])),
            "part_right": geom_pose(jnp.stack([0.5 * depth, inner_w - board, zero]),
                                    jnp.stack([0.5 * depth, board + zero, inner_h])),
            "part_back": geom_pose(jnp.stack([depth - board, zero, zero]),
                                   jnp.stack([board + zero, inner_w, inner_h])),
        }

    def handle_mount(self, p):
        t = p["front"]["thickness"]
        return BodyPose(pos=jnp.stack([-t, 0.0 * t, 0.0 * t]),
                        quat=jnp.asarray(_FRONT_HORIZONTAL, jnp.float32))


@dataclasses.dataclass(frozen=True, eq=False)
class RevoluteDoor(Blueprint):
    """A carcass closed by a door on a vertical hinge at one side, with an L-handle near the
    free edge. `joint.hinge_side` < 0 hinges it on the object's -y side, otherwise on +y."""

    name: str = "revolute_door"
    template: str = "revolute_door"
    joint_type: str = REVOLUTE
    handle: assets.Asset = dataclasses.field(default_factory=assets.LHandle)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "carcass": {"width": (0.30, 0.45), "height": (0.30, 0.45), "depth": (0.30, 0.45),
                    **_CARCASS},
        "front": {"thickness": (0.015, 0.025), "handle_margin": (0.04, 0.06)},
        "joint": {**assets.HINGE.param_ranges, "hinge_side": (-1.0, 1.0)},
        "handle": assets.LHandle().param_ranges,
        "pose": _POSE,
    })

    @staticmethod
    def side(p: Params) -> jax.Array:
        """+1: hinge on the object's -y edge, door spanning +y; -1: mirrored."""
        return jnp.where(p["joint"]["hinge_side"] < 0, -1.0, 1.0)

    def part_frame(self, p):
        c, t, s = p["carcass"], p["front"]["thickness"], self.side(p)
        body = BodyPose(pos=jnp.stack([0.0 * t, -s * 0.5 * c["width"], 0.5 * c["height"]]),
                        quat=jnp.asarray(assets.IDENTITY_QUAT))
        # The free edge swings toward -x for a positive angle about s·z.
        joint = assets.JointAsset.joint(jnp.zeros(3), jnp.stack([0.0 * s, 0.0 * s, s]),
                                        p["joint"])
        extents = jnp.stack([0.5 * t, 0.5 * c["width"], 0.5 * c["height"]])
        return body, joint, extents

    def part_geoms(self, p):
        c, t, s = p["carcass"], p["front"]["thickness"], self.side(p)
        _, _, extents = self.part_frame(p)
        return {"part_panel": geom_pose(jnp.stack([-0.5 * t, s * 0.5 * c["width"], 0.0 * t]),
                                        extents)}

    def handle_mount(self, p):
        c, f, s = p["carcass"], p["front"], self.side(p)
        length = p["handle"]["length"]
        y = s * (c["width"] - f["handle_margin"])
        return BodyPose(pos=jnp.stack([-f["thickness"], y, 0.5 * length]),
                        quat=jnp.asarray(_FRONT_VERTICAL, jnp.float32))
