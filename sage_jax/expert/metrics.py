"""How well a concept instance explains an observed part (the paper's reliability table):
the distance from the observed part's points to the surface of the part rebuilt from concept
parameters — a concept's own blueprint, or a concept class's generic bounding box."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.concepts import classes
from sage_jax.concepts import transforms as tf
from sage_jax.concepts.assets import GeomPose
from sage_jax.concepts.blueprints import Blueprint, KinematicParams, Params


def _norm(x: jax.Array) -> jax.Array:
    """Euclidean norm over the last axis, its gradient 0 (not NaN) at the origin; [..., 3] ->
    [...]."""
    sq = jnp.sum(x * x, axis=-1)
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)


def _pick(x: jax.Array, index: jax.Array, axis: int) -> jax.Array:
    """The entries of x at `index` (an argmin or argmax along `axis`), the gradient reaching
    exactly those. jnp.min/max's gradient instead finds them by comparing x with the result,
    and compiled at LLVM -O0 that made the class fit's gradient NaN."""
    return jnp.squeeze(jnp.take_along_axis(x, jnp.expand_dims(index, axis), axis=axis), axis)


def _min(x: jax.Array, axis: int) -> jax.Array:
    """min along `axis` with a one-hot gradient (`_pick`)."""
    return _pick(x, jnp.argmin(x, axis=axis), axis)


def _max(x: jax.Array, axis: int) -> jax.Array:
    """max along `axis` with a one-hot gradient (`_pick`)."""
    return _pick(x, jnp.argmax(x, axis=axis), axis)


def _surface_distance(kind: str, geom: GeomPose, points: jax.Array) -> jax.Array:
    """Unsigned distance of points [N, 3] (geom frame) to a box, capsule or sphere's surface."""
    if kind == "box":
        q = jnp.abs(points) - geom.size
        outside = _norm(jnp.maximum(q, 0.0))
        return jnp.abs(outside + jnp.minimum(_max(q, axis=-1), 0.0))
    if kind == "capsule":
        r, half = geom.size[0], geom.size[1]
        axis = points.at[:, :2].set(0.0).at[:, 2].set(jnp.clip(points[:, 2], -half, half))
        return jnp.abs(_norm(points - axis) - r)
    if kind == "sphere":
        return jnp.abs(_norm(points) - geom.size[0])
    raise ValueError(f"no surface distance for geom type '{kind}'")


def part_surface_distance(blueprint: Blueprint, params: Params, q: jax.Array,
                          points: jax.Array) -> jax.Array:
    """Distance of each point [N, 3] (world) to the surface of the target part (with its
    handle) of the instance `params` at joint position q; [N]."""
    ps = blueprint.structural_params(params)
    part = blueprint.part_pose(ps, KinematicParams(q=q))
    per_part = []
    for index in range(len(blueprint.parts)):
        dists = []
        for name, g in blueprint.part_geoms(params, index).items():
            pos, quat = tf.compose(part.pos, part.quat, g.pos, g.quat)
            local = (points - pos) @ tf.quat_to_mat(quat)
            dists.append(_surface_distance(blueprint.geom_type(name), g, local))
        per_part.append(_min(jnp.stack(dists), axis=0))
    return jnp.stack(per_part)[blueprint.target(params)]


def box_surface_distance(part: classes.GenericPart, revolute: jax.Array, q: jax.Array,
                         points: jax.Array) -> jax.Array:
    """Distance of each point [N, 3] (world) to the surface of a concept class's generic part
    (its body and handle boxes) at joint position q; [N]."""
    pose = classes.part_pose(part, revolute, q)
    local = (points - pose.pos) @ tf.quat_to_mat(pose.quat)
    per_box = [_surface_distance("box", GeomPose(pos=c, quat=jnp.array([1.0, 0, 0, 0]), size=h),
                                 local - c)
               for c, h in zip(part.box_center, part.box_half, strict=True)]
    return _min(jnp.stack(per_box), axis=0)
