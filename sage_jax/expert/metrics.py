"""How well a concept instance explains an observed part: the distance from the observed
part's points to the surface of the part rebuilt from concept parameters — a concept's own
blueprint, or a concept class's generic bounding box (the paper's reliability table) — and the
two-sided distance between the rebuilt part's whole surface and the true part's, which also
sees what the camera does not."""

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


def _unit_directions(key: jax.Array, n: int) -> jax.Array:
    """n unit vectors [n, 3] uniform on the sphere."""
    d = jax.random.normal(key, (n, 3))
    return d / jnp.linalg.norm(d, axis=-1, keepdims=True)


def _box_samples(key: jax.Array, half: jax.Array, n: int) -> jax.Array:
    """n points [n, 3] uniform on a box's surface (half-sizes [3], its own frame)."""
    k_face, k_uv, k_side = jax.random.split(key, 3)
    areas = jnp.stack([half[1] * half[2], half[0] * half[2], half[0] * half[1]])
    axis = jax.random.choice(k_face, 3, (n,), p=areas / jnp.sum(areas))  # the face's normal
    uv = jax.random.uniform(k_uv, (n, 3), minval=-1.0, maxval=1.0)
    side = jnp.where(jax.random.bernoulli(k_side, 0.5, (n,)), 1.0, -1.0)
    on_face = jnp.where(jax.nn.one_hot(axis, 3) > 0, side[:, None], uv)
    return on_face * half


def _box_area(half: jax.Array) -> jax.Array:
    """A box's surface area from its half-sizes [3]; []."""
    return 8.0 * (half[0] * half[1] + half[1] * half[2] + half[0] * half[2])


def _capsule_samples(key: jax.Array, radius: jax.Array, half: jax.Array, n: int) -> jax.Array:
    """n points [n, 3] uniform on a capsule's surface (axis z, its own frame)."""
    k_part, k_dir, k_z = jax.random.split(key, 3)
    direction = _unit_directions(k_dir, n)
    side = 4.0 * jnp.pi * radius * half
    on_side = jax.random.uniform(k_part, (n,)) < side / (side + 4.0 * jnp.pi * radius ** 2)
    ring = direction.at[:, 2].set(0.0)
    ring = ring / jnp.maximum(jnp.linalg.norm(ring, axis=-1, keepdims=True), 1e-9)
    z = jax.random.uniform(k_z, (n,), minval=-half, maxval=half)
    cylinder = radius * ring + jnp.stack([jnp.zeros(n), jnp.zeros(n), z], axis=-1)
    caps = radius * direction + jnp.sign(direction[:, 2:3]) * jnp.array([0.0, 0.0, 1.0]) * half
    return jnp.where(on_side[:, None], cylinder, caps)


def _geom_samples(key: jax.Array, kind: str, geom: GeomPose, n: int
                  ) -> tuple[jax.Array, jax.Array]:
    """n points [n, 3] uniform on a geom's surface (its own frame) and the surface's area []."""
    if kind == "box":
        return _box_samples(key, geom.size, n), _box_area(geom.size)
    if kind == "capsule":
        r, half = geom.size[0], geom.size[1]
        return _capsule_samples(key, r, half, n), 4.0 * jnp.pi * r * (half + r)
    if kind == "sphere":
        r = geom.size[0]
        return r * _unit_directions(key, n), 4.0 * jnp.pi * r * r
    raise ValueError(f"no surface samples for geom type '{kind}'")


def part_surface_samples(key: jax.Array, blueprint: Blueprint, params: Params, q: jax.Array,
                         per_geom: int) -> tuple[jax.Array, jax.Array]:
    """Points on the whole surface of the target part (with its handle, visible and hidden
    sides) of the instance `params` at joint position q, `per_geom` on each of its geoms:
    world points [P, 3] and their weights [P] (the geom's share of the surface area over
    `per_geom`; 0 on padding), so Σ w·f(x) is f's mean over the surface."""
    ps = blueprint.structural_params(params)
    part = blueprint.part_pose(ps, KinematicParams(q=q))
    per_part = []
    for index in range(len(blueprint.parts)):
        points, areas = [], []
        for i, (name, g) in enumerate(blueprint.part_geoms(params, index).items()):
            local, area = _geom_samples(jax.random.fold_in(key, i), blueprint.geom_type(name),
                                        g, per_geom)
            pos, quat = tf.compose(part.pos, part.quat, g.pos, g.quat)
            points.append(local @ tf.quat_to_mat(quat).T + pos)
            areas.append(jnp.full((per_geom,), area))
        per_part.append((jnp.concatenate(points), jnp.concatenate(areas)))
    size = max(p.shape[0] for p, _ in per_part)
    pad = lambda x: jnp.pad(x, [(0, size - x.shape[0])] + [(0, 0)] * (x.ndim - 1))  # noqa: E731
    points = jnp.stack([pad(p) for p, _ in per_part])[blueprint.target(params)]
    areas = jnp.stack([pad(a) for _, a in per_part])[blueprint.target(params)]
    return points, areas / jnp.sum(areas)


def two_sided_distance(key: jax.Array, blueprint: Blueprint, estimate: Params,
                       q_estimate: jax.Array, truth: Params, q_truth: jax.Array,
                       per_geom: int = 64) -> tuple[jax.Array, jax.Array]:
    """Mean distance (m) from the true target part's whole surface to the part rebuilt from
    `estimate`, and from the rebuilt part's whole surface to the true part; ([], []). Unlike
    the distance from observed points, a part that is too large or misplaced where the camera
    does not see it costs here (the symmetric surface distance is their mean)."""
    k_true, k_est = jax.random.split(key)
    x_true, w_true = part_surface_samples(k_true, blueprint, truth, q_truth, per_geom)
    x_est, w_est = part_surface_samples(k_est, blueprint, estimate, q_estimate, per_geom)
    to_estimate = jnp.sum(w_true * part_surface_distance(blueprint, estimate, q_estimate,
                                                         x_true))
    to_truth = jnp.sum(w_est * part_surface_distance(blueprint, truth, q_truth, x_est))
    return to_estimate, to_truth
