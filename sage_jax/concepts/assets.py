"""Parametric concept assets: free parameters (with sampling ranges), canonical geometry in the
asset frame, and affordance annotations (grasp poses in the asset frame).

Frames. Handles: origin on the mounting surface, +x the outward surface normal, the grasp bar
along +y (a lever: origin at its pivot, the arm along +x). Grasp poses give the gripper's TCP
frame: +x the approach direction, +z the axis the fingers close along; every asset names the
approach direction of its grasps in its own frame (`approach`). Only box, capsule and sphere
geoms are used (MJX collides and ray-casts them; it does neither for cylinders).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from sage_jax.concepts import transforms as tf
from sage_jax.types import PyTreeNode

Params = dict[str, jax.Array]
Range = tuple[float, float]

IDENTITY_QUAT = (1.0, 0.0, 0.0, 0.0)
# Capsules are along their local z; this turns local z onto +y (rotation of -90° about x).
_Z_TO_Y = (math.cos(-math.pi / 4), math.sin(-math.pi / 4), 0.0, 0.0)
# ... and this one local z onto +x (rotation of +90° about y).
_Z_TO_X = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)
# The grasp of a bar along +y from the outward side: approach -x, fingers closing along ±z.
_GRASP_QUATS = ((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 1.0, 0.0))  # Rz(π), Ry(π)
_H = math.sqrt(0.5)
# A lid knob's bar (along +y, standing off the lid along +x) is approached from the robot's
# side (-z, level) and above, pitched KNOB_TILT below level, the fingers closing across the bar
# in the plane of the approach: Ry(π/2 + tilt), and that turned about its own x by π (the
# fingers the other way up). Level (tilt 0), the open lower finger would reach into the lid:
# it stands 5.7 cm below the TCP, the bar 3.2–4.2 cm above the lid.
KNOB_TILT = 1.1
_C, _S = math.cos(0.5 * (0.5 * math.pi + KNOB_TILT)), math.sin(0.5 * (0.5 * math.pi + KNOB_TILT))
_KNOB_GRASP_QUATS = ((_C, 0.0, _S, 0.0), (0.0, _C, 0.0, -_S))
# An arm along +x approached end-on along -x, fingers closing along ±y: half-turns about
# (0, 1, 1)/√2 and (0, 1, -1)/√2.
_END_GRASP_QUATS = ((0.0, 0.0, _H, _H), (0.0, 0.0, _H, -_H))


class GeomPose(PyTreeNode):
    """Pose and MuJoCo size of one geom in its parent frame: pos [3], quat [4], size [3]."""

    pos: jax.Array
    quat: jax.Array
    size: jax.Array


class Grasps(PyTreeNode):
    """A grasp set: TCP positions [K, 3] and orientations [K, 4] (w, x, y, z)."""

    pos: jax.Array
    quat: jax.Array

    def transform(self, pos: jax.Array, quat: jax.Array) -> Grasps:
        """The grasp set expressed in the parent frame of the frame (pos [3], quat [4])."""
        return Grasps(
            pos=pos + jax.vmap(lambda p: tf.quat_rotate(quat, p))(self.pos),
            quat=jax.vmap(lambda q: tf.quat_mul(quat, q))(self.quat),
        )

    def nearest(self, pos: jax.Array, quat: jax.Array) -> tuple[jax.Array, jax.Array]:
        """The grasp nearest the pose (pos [3], quat [4]) by the pose distance Dist (eq. 7):
        its position [3] and orientation [4]."""
        dist = jax.vmap(lambda p, q: tf.pose_distance(pos, quat, p, q))(self.pos, self.quat)
        k = jnp.argmin(dist)
        return self.pos[k], self.quat[k]


def geom_pose(pos, size, quat=IDENTITY_QUAT) -> GeomPose:
    """A GeomPose from array-likes (size padded to 3 entries)."""
    size = jnp.asarray(size, jnp.float32)
    size = jnp.concatenate([size, jnp.zeros(3 - size.shape[0], jnp.float32)])
    return GeomPose(pos=jnp.asarray(pos, jnp.float32), quat=jnp.asarray(quat, jnp.float32),
                    size=size)


def move_geom(g: GeomPose, pos: jax.Array, quat: jax.Array) -> GeomPose:
    """The geom re-expressed in the parent of the frame (pos, quat)."""
    p, q = tf.compose(pos, quat, g.pos, g.quat)
    return GeomPose(pos=p, quat=q, size=g.size)


@dataclasses.dataclass(frozen=True)
class Asset:
    """A parametric primitive: its free parameters with default sampling ranges (SI units)."""

    name: str
    param_ranges: dict[str, Range]
    geom_types: dict[str, str]  # geom suffix -> MuJoCo geom type (box, capsule, sphere)
    approach: tuple[float, float, float] = (-1.0, 0.0, 0.0)  # grasp approach, asset frame


@dataclasses.dataclass(frozen=True)
class CuboidPanel(Asset):
    """A box panel given by its half extents along x, y, z."""

    name: str = "cuboid"
    param_ranges: dict[str, Range] = dataclasses.field(default_factory=dict)
    geom_types: dict[str, str] = dataclasses.field(default_factory=lambda: {"": "box"})

    @staticmethod
    def geoms(center: jax.Array, half_extents: jax.Array) -> dict[str, GeomPose]:
        """The panel's single box geom."""
        return {"": geom_pose(center, half_extents)}


@dataclasses.dataclass(frozen=True)
class BarHandle(Asset):
    """A straight bar (capsule along +y) held off the surface by two posts."""

    name: str = "bar_handle"
    param_ranges: dict[str, Range] = dataclasses.field(default_factory=lambda: {
        "length": (0.08, 0.16), "radius": (0.008, 0.012), "standoff": (0.035, 0.05)})
    geom_types: dict[str, str] = dataclasses.field(default_factory=lambda: {
        "bar": "capsule", "post_a": "box", "post_b": "box"})

    @staticmethod
    def geoms(p: Params) -> dict[str, GeomPose]:
        """Bar and posts in the handle frame."""
        half, r, s = 0.5 * p["length"], p["radius"], p["standoff"]
        post = jnp.stack([0.5 * s, 0.7 * r, 0.7 * r])
        y_post = half - r
        return {
            "bar": geom_pose(jnp.stack([s, 0.0 * s, 0.0 * s]), jnp.stack([r, half]), _Z_TO_Y),
            "post_a": geom_pose(jnp.stack([0.5 * s, -y_post, 0.0 * s]), post),
            "post_b": geom_pose(jnp.stack([0.5 * s, y_post, 0.0 * s]), post),
        }

    @staticmethod
    def grasps(p: Params) -> Grasps:
        """Grasps at three points along the bar, each with the fingers either way up: K = 6."""
        ys = jnp.array([-0.5, 0.0, 0.5]) * (0.5 * p["length"] - p["radius"])
        return _bar_grasps(p["standoff"], ys)


@dataclasses.dataclass(frozen=True)
class LHandle(Asset):
    """An L-shaped pull: one post out of the surface, then a bar along +y from its tip."""

    name: str = "l_handle"
    param_ranges: dict[str, Range] = dataclasses.field(default_factory=lambda: {
        "length": (0.10, 0.18), "radius": (0.008, 0.012), "standoff": (0.035, 0.05)})
    geom_types: dict[str, str] = dataclasses.field(default_factory=lambda: {
        "bar": "capsule", "post": "box"})

    @staticmethod
    def geoms(p: Params) -> dict[str, GeomPose]:
        """Post at y = 0 and bar over y in [0, length], in the handle frame."""
        half, r, s = 0.5 * p["length"], p["radius"], p["standoff"]
        return {
            "bar": geom_pose(jnp.stack([s, half, 0.0 * s]), jnp.stack([r, half]), _Z_TO_Y),
            "post": geom_pose(jnp.stack([0.5 * s, r, 0.0 * s]), jnp.stack([0.5 * s, r, r])),
        }

    @staticmethod
    def grasps(p: Params) -> Grasps:
        """Grasps at 40 %, 60 % and 80 % along the bar, fingers either way up: K = 6."""
        ys = jnp.array([0.4, 0.6, 0.8]) * p["length"]
        return _bar_grasps(p["standoff"], ys)


def _grasps(pos: jax.Array, quats) -> Grasps:
    """Every position [n, 3] with each of the orientations in `quats`; K = n·len(quats)."""
    quats = jnp.asarray(quats, jnp.float32)
    return Grasps(pos=jnp.tile(pos, (quats.shape[0], 1)),
                  quat=jnp.repeat(quats, pos.shape[0], axis=0))


def _bar_grasps(standoff: jax.Array, ys: jax.Array) -> Grasps:
    """Grasps centred on a bar along +y at x = standoff, at the given y; K = 2·len(ys)."""
    pos = jnp.stack([jnp.full_like(ys, standoff), ys, jnp.zeros_like(ys)], axis=-1)
    return _grasps(pos, _GRASP_QUATS)


@dataclasses.dataclass(frozen=True)
class LoopKnob(Asset):
    """A lid knob: a short bar (capsule along +y) on two posts, grasped from the front and
    above (KNOB_TILT below level), the fingers closing across the bar, the lower one in front
    of and under it."""

    name: str = "loop_knob"
    param_ranges: dict[str, Range] = dataclasses.field(default_factory=lambda: {
        "length": (0.06, 0.10), "radius": (0.007, 0.010), "standoff": (0.032, 0.042)})
    geom_types: dict[str, str] = dataclasses.field(default_factory=lambda: {
        "bar": "capsule", "post_a": "box", "post_b": "box"})
    approach: tuple[float, float, float] = (-math.sin(KNOB_TILT), 0.0, -math.cos(KNOB_TILT))

    @staticmethod
    def geoms(p: Params) -> dict[str, GeomPose]:
        """Bar and posts in the knob frame (as a bar handle's)."""
        return BarHandle.geoms(p)

    @staticmethod
    def grasps(p: Params) -> Grasps:
        """Grasps at three points along the bar, fingers either way up: K = 6."""
        ys = jnp.array([-0.3, 0.0, 0.3]) * (0.5 * p["length"] - p["radius"])
        pos = jnp.stack([jnp.full_like(ys, p["standoff"]), ys, jnp.zeros_like(ys)], axis=-1)
        return _grasps(pos, _KNOB_GRASP_QUATS)


@dataclasses.dataclass(frozen=True)
class Lever(Asset):
    """A lever arm (capsule along +x from the pivot), grasped end-on near its tip with the
    fingers either side of it, so that a push along the swing direction is a finger's push."""

    name: str = "lever"
    param_ranges: dict[str, Range] = dataclasses.field(default_factory=lambda: {
        "length": (0.09, 0.13), "radius": (0.008, 0.011)})
    geom_types: dict[str, str] = dataclasses.field(default_factory=lambda: {"arm": "capsule"})

    @staticmethod
    def geoms(p: Params) -> dict[str, GeomPose]:
        """The arm in the lever frame."""
        half = 0.5 * p["length"]
        return {"arm": geom_pose(jnp.stack([half, 0.0 * half, 0.0 * half]),
                                 jnp.stack([p["radius"], half]), _Z_TO_X)}

    @staticmethod
    def grasps(p: Params) -> Grasps:
        """End-on grasps 1.5, 2.5 and 3.5 cm in from the tip, fingers either way: K = 6."""
        xs = p["length"] - jnp.array([0.015, 0.025, 0.035])
        pos = jnp.stack([xs, jnp.zeros_like(xs), jnp.zeros_like(xs)], axis=-1)
        return _grasps(pos, _END_GRASP_QUATS)


# Where along a gripped edge its three grasps lie, as fractions of the edge's half length.
EDGE_GRASPS_ALONG = (-0.4, 0.0, 0.4)


@dataclasses.dataclass(frozen=True)
class EdgeGrip(Asset):
    """The free edge of a panel (a laptop lid), pinched across its thickness: no geoms of its
    own. `inset` is how far in from the edge the fingers close; `span` (set by the blueprint)
    the half length of the edge."""

    name: str = "edge_grip"
    param_ranges: dict[str, Range] = dataclasses.field(default_factory=lambda: {
        "inset": (0.012, 0.016)})
    geom_types: dict[str, str] = dataclasses.field(default_factory=dict)

    @staticmethod
    def geoms(p: Params) -> dict[str, GeomPose]:
        """None: the panel itself is grasped."""
        return {}

    @staticmethod
    def grasps(p: Params) -> Grasps:
        """Grasps at three points along the edge, fingers either way up: K = 6."""
        ys = jnp.array(EDGE_GRASPS_ALONG) * p["span"]
        return _bar_grasps(-p["inset"], ys)


@dataclasses.dataclass(frozen=True)
class ArcHandle(Asset):
    """A bucket's swing handle: two arms out from the pivots at y = ±span, joined by a bar
    (capsule along +y) at x = arm. `arm` and `span` are set by the blueprint from the bucket's
    size and the free `reach` (how far the bar lies beyond the bucket's wall when folded)."""

    name: str = "arc_handle"
    param_ranges: dict[str, Range] = dataclasses.field(default_factory=lambda: {
        "radius": (0.007, 0.010), "reach": (0.04, 0.06)})
    geom_types: dict[str, str] = dataclasses.field(default_factory=lambda: {
        "bar": "capsule", "arm_a": "box", "arm_b": "box"})

    @staticmethod
    def geoms(p: Params) -> dict[str, GeomPose]:
        """Bar and arms in the handle frame (origin on the pivot axis)."""
        arm, span, r = p["arm"], p["span"], p["radius"]
        beam = jnp.stack([0.5 * arm, 0.5 * r, 0.5 * r])
        return {
            "bar": geom_pose(jnp.stack([arm, 0.0 * arm, 0.0 * arm]), jnp.stack([r, span]),
                             _Z_TO_Y),
            "arm_a": geom_pose(jnp.stack([0.5 * arm, -span, 0.0 * arm]), beam),
            "arm_b": geom_pose(jnp.stack([0.5 * arm, span, 0.0 * arm]), beam),
        }

    @staticmethod
    def grasps(p: Params) -> Grasps:
        """Grasps at three points along the bar, fingers either way up: K = 6."""
        ys = jnp.array([-0.3, 0.0, 0.3]) * p["span"]
        return _bar_grasps(p["arm"], ys)


class JointFrame(PyTreeNode):
    """A joint in its body frame: anchor pos [3], unit axis [3], range [2] (m or rad)."""

    pos: jax.Array
    axis: jax.Array
    range: jax.Array


@dataclasses.dataclass(frozen=True)
class JointAsset(Asset):
    """A one-DoF joint with range [0, p['range']]: `slide` (the part translates by P_k metres
    along the axis) or `hinge` (it rotates by P_k radians about the axis through the anchor)."""

    geom_types: dict[str, str] = dataclasses.field(default_factory=dict)
    mj_type: str = "slide"


# The prismatic joint assets (drawer slides, a lid lifted off, a window sash raised) and the
# revolute ones (door, lid and handle hinges, a lever pivot).
SLIDE_TRACK = JointAsset(name="slide_track", param_ranges={"range": (0.20, 0.30)},
                         mj_type="slide")
LIFT = JointAsset(name="lift", param_ranges={"range": (0.10, 0.16)}, mj_type="slide")
SASH = JointAsset(name="sash", param_ranges={"range": (0.08, 0.13)}, mj_type="slide")
HINGE = JointAsset(name="hinge", param_ranges={"range": (1.4, 1.9)}, mj_type="hinge")
LID_HINGE = JointAsset(name="lid_hinge", param_ranges={"range": (1.6, 2.0)}, mj_type="hinge")
HANDLE_HINGE = JointAsset(name="handle_hinge", param_ranges={"range": (1.35, 1.6)},
                          mj_type="hinge")
PIVOT = JointAsset(name="pivot", param_ranges={"range": (0.8, 1.2)}, mj_type="hinge")
