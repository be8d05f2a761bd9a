"""SAGE losses (paper §3.3–3.4): kinematic-constraint supervision L_kcs, representation
alignment L_align with its decaying weight λ_a(t), and the total-loss combiner.

Reading of the paper: it writes L_align = E[S_cos(·,·)]; minimising a similarity would push the
features apart, so this is the cosine *discrepancy* 1 − cos.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_EPS = 1e-8


def safe_cosine(a: jax.Array, b: jax.Array) -> jax.Array:
    """cos(a, b) along the last axis, 0 (with a finite gradient) where either is ~0; [..., D]."""
    dot = jnp.sum(a * b, axis=-1)
    sq = jnp.sum(a * a, axis=-1) * jnp.sum(b * b, axis=-1)
    safe = sq > _EPS * _EPS
    return jnp.where(safe, dot * jax.lax.rsqrt(jnp.where(safe, sq, 1.0)), 0.0)


def kcs_loss(a_trans: jax.Array, v_star: jax.Array) -> jax.Array:
    """L_kcs = 1 − cos(a_trans, v*) (eq. 4), 0 aligned, 2 opposite, 1 at a_trans = 0;
    [..., 3], [..., 3] -> [...]."""
    return 1.0 - safe_cosine(a_trans, v_star)


def align_loss(adapted: jax.Array, teacher: jax.Array) -> jax.Array:
    """L_align = mean over tokens of 1 − cos(Adapter(F_VLA), teacher features); [N, D] x2 -> []."""
    return jnp.mean(1.0 - safe_cosine(adapted, teacher))


def align_weight(step: jax.Array, lambda0: float = 0.5, horizon: float = 1.0) -> jax.Array:
    """λ_a(t) = λ_a0 · max(0, 1 − t / T_a); [] -> []."""
    return lambda0 * jnp.maximum(0.0, 1.0 - jnp.asarray(step, jnp.float32) / horizon)


def total_loss(task: jax.Array, kcs: jax.Array, align: jax.Array, lambda_k: float = 0.5,
               lambda_a: jax.Array | float = 0.0) -> tuple[jax.Array, dict[str, jax.Array]]:
    """L = L_task + λ_k·L_kcs + λ_a(t)·L_align (eq. 9), with every term in the metrics; [] -> []."""
    loss = task + lambda_k * kcs + lambda_a * align
    return loss, {"loss": loss, "loss_task": task, "loss_kcs": kcs, "loss_align": align,
                  "lambda_align": jnp.asarray(lambda_a, jnp.float32)}
