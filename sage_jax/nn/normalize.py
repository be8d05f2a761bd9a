"""Running mean/variance of observations (merged batch by batch with Chan's parallel update),
stored in the policy's parameter dict and kept out of the gradient."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def running_stats_init(dim: int) -> dict[str, jax.Array]:
    """Empty statistics: mean [D] 0, var [D] 1, count [] 0."""
    return {"mean": jnp.zeros((dim,), jnp.float32), "var": jnp.ones((dim,), jnp.float32),
            "count": jnp.zeros((), jnp.float32)}


def running_stats_update(stats: dict[str, jax.Array], x: jax.Array) -> dict[str, jax.Array]:
    """Statistics after also seeing the samples x [N, D]."""
    n = jnp.float32(x.shape[0])
    mean_b, var_b = jnp.mean(x, axis=0), jnp.var(x, axis=0)
    count = stats["count"] + n
    delta = mean_b - stats["mean"]
    mean = stats["mean"] + delta * n / count
    m2 = stats["var"] * stats["count"] + var_b * n + delta ** 2 * stats["count"] * n / count
    return {"mean": mean, "var": m2 / count, "count": count}


def normalize(stats: dict[str, jax.Array], x: jax.Array, clip: float = 5.0) -> jax.Array:
    """(x − mean) / std, clipped to ±clip, with the statistics held constant; [..., D]."""
    stats = jax.lax.stop_gradient(stats)
    z = (x - stats["mean"]) * jax.lax.rsqrt(stats["var"] + 1e-6)
    return jnp.clip(z, -clip, clip)
