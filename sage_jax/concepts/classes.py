"""Shared concept classes: the joint kinds that recur across object categories — a slide, a
hinge about a vertical axis, a hinge about a horizontal axis — each with one generic P_s (the
target part as its bounding box on a joint). A category never seen in training (a pot's lid,
a bucket's handle) is still an instance of a known class, so it can be identified and
instantiated as one (the paper's held-out categories reuse its library's concepts)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.concepts import blueprints as bp
from sage_jax.concepts import transforms as tf
from sage_jax.concepts.assets import KNOB_TILT, GeomPose, Grasps
from sage_jax.types import PyTreeNode

CLASSES = ("slide", "vertical_hinge", "horizontal_hinge")
SLIDE, VERTICAL_HINGE, HORIZONTAL_HINGE = range(len(CLASSES))
# A hinge is vertical when its axis is within 45° of the world's z.
_VERTICAL_COS = 0.7071


class GenericPart(PyTreeNode):
    """A concept class's generic P_s in the world frame, at P_k = 0: the joint's origin [3]
    (also the part frame's origin), the part frame's heading about z [] (every blueprint's
    part frames are yawed only), the unit joint axis [3], the part's body and handle as two
    boxes in the part frame (centres [2, 3], half extents [2, 3]; `part_boxes`) and the joint
    range [2]."""

    origin: jax.Array
    yaw: jax.Array
    axis: jax.Array
    box_center: jax.Array
    box_half: jax.Array
    joint_range: jax.Array


def class_of(ps: bp.StructuralParams) -> jax.Array:
    """The concept class (index into CLASSES) of a target part's P_s; [] int32."""
    vertical = jnp.abs(ps.axis_dir[2]) > _VERTICAL_COS
    return jnp.where(ps.revolute, jnp.where(vertical, VERTICAL_HINGE, HORIZONTAL_HINGE),
                     SLIDE).astype(jnp.int32)


def _geom_half_extents(kind: str, geom: GeomPose) -> jax.Array:
    """Half extents [3] of a box, capsule (along its z) or sphere's bounding box in its
    parent frame."""
    rot = jnp.abs(tf.quat_to_mat(geom.quat))
    if kind == "box":
        return rot @ geom.size
    if kind == "capsule":
        return rot[:, 2] * geom.size[1] + geom.size[0]
    if kind == "sphere":
        return jnp.full(3, geom.size[0])
    raise ValueError(f"no bounding box for geom type '{kind}'")


def _bounding_box(blueprint: bp.Blueprint, geoms: dict[str, GeomPose]
                  ) -> tuple[jax.Array, jax.Array]:
    """Lower and upper corners [3] of the geoms' bounding box in their frame."""
    half = jnp.stack([_geom_half_extents(blueprint.geom_type(n), g) for n, g in geoms.items()])
    pos = jnp.stack([g.pos for g in geoms.values()])
    return jnp.min(pos - half, axis=0), jnp.max(pos + half, axis=0)


def part_boxes(blueprint: bp.Blueprint, p: bp.Params) -> tuple[jax.Array, jax.Array]:
    """The target part's two bounding boxes in the part frame — its body's, then its handle's
    (a part that is all handle, as a bucket's, or has none, as a laptop's lid, has its one box
    twice): centres [2, 3] and half extents [2, 3]."""
    boxes = []
    for index, spec in enumerate(blueprint.part_specs(p)):
        every = blueprint.part_geoms(p, index)
        handle = {n: g for n, g in every.items() if n not in spec.geoms}
        corners = [_bounding_box(blueprint, spec.geoms or handle),
                   _bounding_box(blueprint, handle or spec.geoms)]
        boxes.append(jax.tree.map(lambda *x: jnp.stack(x), *corners))
    lo, hi = jax.tree.map(lambda *x: jnp.stack(x)[blueprint.target(p)], *boxes)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def generic_part(blueprint: bp.Blueprint, p: bp.Params) -> GenericPart:
    """The generic P_s of the instance `p`'s target part."""
    ps = blueprint.structural_params(p)
    center, half = part_boxes(blueprint, p)
    w, z = ps.part_quat[0], ps.part_quat[3]
    return GenericPart(origin=ps.part_pos, yaw=2.0 * jnp.arctan2(z, w), axis=ps.axis_dir,
                       box_center=center, box_half=half, joint_range=ps.joint_range)


def structural_params(part: GenericPart, revolute: jax.Array) -> bp.StructuralParams:
    """P_s of a generic part (on a hinge where `revolute` [], else a slide): its joint, its
    part frame and its body box's half extents, the handle frame at the handle box's centre."""
    heading = tf.yaw_quat(part.yaw)
    return bp.StructuralParams(
        axis_origin=part.origin, axis_dir=part.axis, joint_range=part.joint_range,
        revolute=revolute, part_pos=part.origin, part_quat=heading,
        part_extents=part.box_half[0],
        handle_pos=part.origin + tf.quat_rotate(heading, part.box_center[1]),
        handle_quat=heading)


def part_pose(part: GenericPart, revolute: jax.Array, q: jax.Array) -> bp.BodyPose:
    """World pose of the generic part's frame at joint position q."""
    ps = structural_params(part, revolute)
    return bp.moved_pose(ps, bp.KinematicParams(q=q), ps.part_pos, ps.part_quat)


# Where along the grasped bar the generic G_set's three grasps lie: a side-on bar's, as
# fractions of its half length from its middle; a lever's, in bar radii in from its tip.
_ALONG_BAR = (-0.4, 0.0, 0.4)
_FROM_TIP = (1.5, 2.5, 3.5)


def generic_grasps(part: GenericPart) -> Grasps:
    """A generic part's G_set at P_k = 0 in the world frame, K = 6: its handle box read as a
    bar, as the blueprints' handles are grasped. Every blueprint's gripper approaches along
    the part frame's +x (the handle faces −x), so the part frame's heading carries the
    approach. The fingers close across the thinner of the box's y and z extents; the bar runs
    along the other, or along x where the box is longest in x (a lever, grasped end-on); the
    bar's radius is the box's smallest half extent. The grasps lie on the bar's axis at its
    outer side (toward −x), on the box's far side from the body across the fingers (a knob
    on posts), at three points along it, each with the fingers either way; a knob standing
    up from its part is approached from above, pitched `assets.KNOB_TILT` below level."""
    center, half = part.box_center[1], part.box_half[1]
    radius = jnp.min(half)
    closes_z = half[2] < half[1]
    along = jnp.where(closes_z, 1, 2)  # the bar's axis: y or z (x for a lever)
    close = 3 - along
    eye = jnp.eye(3)
    across = (jnp.sign(center[close] - part.box_center[0][close])
              * (half[close] - radius) * eye[close])
    outer = center.at[0].set(center[0] - half[0] + radius) + across
    side = outer + jnp.asarray(_ALONG_BAR)[:, None] * (half[along] - radius) * eye[along]
    tip = outer + (jnp.asarray(_FROM_TIP)[:, None] - 1.0) * radius * eye[0]
    pos = jnp.where(half[0] > half[along], tip, side)
    # The TCP's x is the approach (+x), its z the closing axis, ±z or ±y: a turn about x.
    turns = jnp.where(closes_z, jnp.array([0.0, jnp.pi]), jnp.array([-0.5, 0.5]) * jnp.pi)
    local = jax.vmap(lambda a: tf.axis_angle_quat(eye[0], a))(turns)
    knob_up = closes_z & (across[2] > 0.0)
    pitch = tf.axis_angle_quat(eye[1], jnp.where(knob_up, KNOB_TILT, 0.0))
    local = jax.vmap(lambda q: tf.quat_mul(pitch, q))(local)
    heading = tf.yaw_quat(part.yaw)
    return Grasps(pos=jnp.tile(pos, (2, 1)),
                  quat=jnp.repeat(local, 3, axis=0)).transform(part.origin, heading)
