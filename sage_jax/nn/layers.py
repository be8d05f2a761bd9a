"""Linear, MLP, layer norm and batch norm as init/apply pairs over dicts of arrays."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp

Params = dict[str, jax.Array | dict]


def linear_init(key: jax.Array, in_dim: int, out_dim: int, scale: float = 1.0) -> Params:
    """Weights [in, out] from a scaled LeCun-normal, bias [out] zero."""
    w = jax.random.normal(key, (in_dim, out_dim), jnp.float32) * (scale / jnp.sqrt(in_dim))
    return {"w": w, "b": jnp.zeros((out_dim,), jnp.float32)}


def linear(params: Params, x: jax.Array) -> jax.Array:
    """x @ w + b; [..., in] -> [..., out]."""
    return x @ params["w"] + params["b"]


def mlp_init(key: jax.Array, sizes: Sequence[int], final_scale: float = 1.0) -> Params:
    """An MLP with layer sizes (in, hidden..., out); the last layer scaled by `final_scale`."""
    keys = jax.random.split(key, len(sizes) - 1)
    n = len(sizes) - 1
    return {f"layer{i}": linear_init(k, sizes[i], sizes[i + 1],
                                     final_scale if i == n - 1 else jnp.sqrt(2.0))
            for i, k in enumerate(keys)}


def mlp(params: Params, x: jax.Array,
        activation: Callable[[jax.Array], jax.Array] = jax.nn.relu) -> jax.Array:
    """Linear layers, `activation` between them (none after the last); [..., in] -> [..., out]."""
    n = len(params)
    for i in range(n):
        x = linear(params[f"layer{i}"], x)
        if i < n - 1:
            x = activation(x)
    return x


def layer_norm_init(dim: int) -> Params:
    """Scale [dim] one, offset [dim] zero."""
    return {"scale": jnp.ones((dim,), jnp.float32), "offset": jnp.zeros((dim,), jnp.float32)}


def layer_norm(params: Params, x: jax.Array, eps: float = 1e-5) -> jax.Array:
    """Normalise over the last axis, then scale and shift; [..., D] -> [..., D]."""
    mean = jnp.mean(x, axis=-1, keepdims=True)
    var = jnp.var(x, axis=-1, keepdims=True)
    return (x - mean) * jax.lax.rsqrt(var + eps) * params["scale"] + params["offset"]


def batch_norm_init(dim: int) -> tuple[Params, Params]:
    """(learned params: scale, offset [dim]; running statistics: mean, var [dim])."""
    stats = {"mean": jnp.zeros((dim,), jnp.float32), "var": jnp.ones((dim,), jnp.float32)}
    return layer_norm_init(dim), stats


def batch_norm(params: Params, stats: Params, x: jax.Array, train: bool,
               momentum: float = 0.9, eps: float = 1e-5) -> tuple[jax.Array, Params]:
    """Batch norm over every axis but the last; in training it uses (and folds into the running
    statistics) the batch's statistics, in evaluation the running ones; [..., D] -> [..., D]."""
    if train:
        axes = tuple(range(x.ndim - 1))
        mean, var = jnp.mean(x, axis=axes), jnp.var(x, axis=axes)
        stats = {"mean": momentum * stats["mean"] + (1 - momentum) * mean,
                 "var": momentum * stats["var"] + (1 - momentum) * var}
    else:
        mean, var = stats["mean"], stats["var"]
    y = (x - mean) * jax.lax.rsqrt(var + eps) * params["scale"] + params["offset"]
    return y, stats
