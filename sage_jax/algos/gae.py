"""Generalised advantage estimation over a [T, B] rollout."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(rewards: jax.Array, values: jax.Array, dones: jax.Array, truncated: jax.Array,
        last_value: jax.Array, gamma: float, lam: float) -> tuple[jax.Array, jax.Array]:
    """Advantages and returns (targets), [T, B] each.

    values[t] = V(s_t); last_value = V(s_T) [B]. A step with `done` does not bootstrap from the
    next state (the env reset there). A truncated step (time limit, or a physics blow-up) did
    not end in a terminal state; its successor's value is unknown after the autoreset, so
    V(s_t) stands in for V(s_{t+1}) (the usual estimate for an unfinished episode).
    """
    next_values = jnp.concatenate([values[1:], last_value[None]], axis=0)
    terminal = dones & ~truncated
    bootstrap = jnp.where(truncated, values, next_values) * (1.0 - terminal)
    deltas = rewards + gamma * bootstrap - values
    carry_mask = 1.0 - dones.astype(jnp.float32)

    def backward(adv_next, inputs):
        delta, mask = inputs
        adv = delta + gamma * lam * mask * adv_next
        return adv, adv

    _, advantages = jax.lax.scan(backward, jnp.zeros_like(last_value), (deltas, carry_mask),
                                 reverse=True)
    return advantages, advantages + values
