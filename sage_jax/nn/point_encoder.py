"""Point-Transformer-style encoder of a point cloud (the concept expert's structural encoder):
farthest-point sampling of G group centres, the k nearest points of each centre as its group,
a small PointNet per group (shared MLP, max-pool) as its token, plus an embedding of the centre,
then transformer blocks over the G tokens."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from sage_jax.nn import attention, layers
from sage_jax.nn.layers import Params


@dataclasses.dataclass(frozen=True)
class PointEncoderConfig:
    """Sizes; the paper's structural head uses groups=128, group_size=32, depth=12, heads=6
    (and a width divisible by 6, e.g. dim=384); the defaults are CPU-sized."""

    groups: int = 32
    group_size: int = 16
    dim: int = 64
    depth: int = 2
    heads: int = 4


def farthest_point_sampling(points: jax.Array, num: int) -> jax.Array:
    """Indices of `num` points, each the farthest from those chosen before it, starting from
    point 0; [N, 3] -> [num] int32."""
    def step(carry, _):
        dist, last = carry
        dist = jnp.minimum(dist, jnp.sum((points - points[last]) ** 2, axis=-1))
        nxt = jnp.argmax(dist).astype(jnp.int32)
        return (dist, nxt), last

    init = (jnp.full(points.shape[0], jnp.inf, points.dtype), jnp.int32(0))
    _, chosen = jax.lax.scan(step, init, None, length=num)
    return chosen


def knn_groups(points: jax.Array, centres: jax.Array, k: int) -> jax.Array:
    """Indices of the k nearest points of each centre, nearest first; [N, 3], [G, 3] -> [G, k]."""
    d2 = jnp.sum((centres[:, None, :] - points[None, :, :]) ** 2, axis=-1)
    return jax.lax.top_k(-d2, k)[1]


def group(points: jax.Array, groups: int, group_size: int) -> tuple[jax.Array, jax.Array]:
    """Group centres [G, 3] and each group's points relative to its centre [G, k, 3]."""
    centres = points[farthest_point_sampling(points, groups)]
    members = points[knn_groups(points, centres, group_size)]
    return centres, members - centres[:, None, :]


def init(key: jax.Array, cfg: PointEncoderConfig) -> Params:
    keys = jax.random.split(key, 3 + cfg.depth)
    return {
        "pointnet": layers.mlp_init(keys[0], (3, cfg.dim, cfg.dim)),
        "centre": layers.mlp_init(keys[1], (3, cfg.dim, cfg.dim)),
        "blocks": [attention.transformer_block_init(k, cfg.dim) for k in keys[3:]],
        "norm": layers.layer_norm_init(cfg.dim),
    }


def encode_groups(params: Params, cfg: PointEncoderConfig, centres: jax.Array,
                  local: jax.Array) -> jax.Array:
    """Tokens [G, D] of given groups: centres [G, 3] and their points relative to them
    [G, k, 3] (any k)."""
    tokens = jnp.max(layers.mlp(params["pointnet"], local, jax.nn.gelu), axis=1)  # [G, D]
    x = tokens + layers.mlp(params["centre"], centres, jax.nn.gelu)
    for block in params["blocks"]:
        x = attention.transformer_block(block, x, cfg.heads)
    return layers.layer_norm(params["norm"], x)


def apply(params: Params, cfg: PointEncoderConfig, points: jax.Array
          ) -> tuple[jax.Array, jax.Array]:
    """Object tokens [G, D] and their centres [G, 3] of one cloud [N, 3] (N >= group_size)."""
    centres, local = group(points, cfg.groups, cfg.group_size)
    return encode_groups(params, cfg, centres, local), centres
