"""Parametric concept assets: free parameters (with sampling ranges), canonical geometry in the
asset frame, and affordance annotations (grasp poses in the asset frame).

Frames. Handles: origin on the mounting surface, +x the outward surface normal, the grasp bar
along +y. Grasp poses give the gripper's TCP frame: +x the approach direction, +z the axis the
fingers close along. Only box, capsule and sphere geoms are used (MJX collides and ray-casts
them; it does neither for cylinders).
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
# The grasp of a bar along +y from the outward side: approach -x, fingers closing along ±z.
_GRASP_QUATS = ((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 1.0, 0.0))  # Rz(π), Ry(π)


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


def _bar_grasps(standoff: jax.Array, ys: jax.Array) -> Grasps:
    """Grasps centred on a bar along +y at x = standoff, at the given y; K = 2·len(ys)."""
    pos = jnp.stack([jnp.full_like(ys, standoff), ys, jnp.zeros_like(ys)], axis=-1)
    quats = jnp.asarray(_GRASP_QUATS, jnp.float32)
    return Grasps(
        pos=jnp.concatenate([pos, pos]),
        quat=jnp.repeat(quats, ys.shape[0], axis=0),
    )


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

    @staticmethod
    def joint(anchor: jax.Array, axis: jax.Array, p: Params) -> JointFrame:
        """The joint frame in its body frame."""
        return JointFrame(pos=anchor, axis=axis, range=jnp.stack([0.0 * p["range"],
                                                                  p["range"]]))


# The prismatic joint asset (drawer slides) and the revolute one (door hinges).
SLIDE_TRACK = JointAsset(name="slide_track", param_ranges={"range": (0.20, 0.30)},
                         mj_type="slide")
HINGE = JointAsset(name="hinge", param_ranges={"range": (1.4, 1.9)}, mj_type="hinge")
