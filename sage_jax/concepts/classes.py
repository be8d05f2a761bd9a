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
from sage_jax.concepts.assets import GeomPose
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


def part_pose(part: GenericPart, revolute: jax.Array, q: jax.Array) -> bp.BodyPose:
    """World pose of the generic part's frame at joint position q."""
    heading = tf.yaw_quat(part.yaw)
    ps = bp.StructuralParams(axis_origin=part.origin, axis_dir=part.axis,
                          joint_range=part.joint_range, revolute=revolute,
                          part_pos=part.origin, part_quat=heading, part_extents=part.box_half[0],
                          handle_pos=part.origin, handle_quat=heading)
    return bp.moved_pose(ps, bp.KinematicParams(q=q), part.origin, heading)
