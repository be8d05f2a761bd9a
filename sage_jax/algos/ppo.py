"""PPO (clipped surrogate, value loss, entropy bonus, normalised advantages) with the SAGE
kinematic-constraint term λ_k·L_kcs on the action mean's translation."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.algos.config import PPOConfig
from sage_jax.algos.rollout import PolicyApply
from sage_jax.guidance.losses import kcs_loss
from sage_jax.nn.distributions import DiagNormal
from sage_jax.types import PyTreeNode


class Batch(PyTreeNode):
    """A flattened minibatch of [N] samples."""

    obs: dict[str, jax.Array]
    action: jax.Array
    log_prob: jax.Array
    advantage: jax.Array
    target: jax.Array
    value: jax.Array
    v_star: jax.Array
    kcs_mask: jax.Array


def policy_terms(dist: DiagNormal, batch: Batch, advantage: jax.Array,
                 clip_eps: float) -> dict[str, jax.Array]:
    """The clipped-surrogate policy loss and its diagnostics, shared by PPO and GRPO, and
    L_kcs (eq. 4) on the action mean's translation where the gripper is engaged."""
    log_ratio = dist.log_prob(batch.action) - batch.log_prob
    ratio = jnp.exp(log_ratio)
    surrogate = jnp.minimum(ratio * advantage,
                            jnp.clip(ratio, 1 - clip_eps, 1 + clip_eps) * advantage)
    return {
        "policy_loss": -jnp.mean(surrogate),
        "entropy": jnp.mean(dist.entropy()),
        "loss_kcs": masked_mean(kcs_loss(dist.mean[..., :3], batch.v_star), batch.kcs_mask),
        "approx_kl": jnp.mean((ratio - 1) - log_ratio),
        "clip_fraction": jnp.mean(jnp.abs(ratio - 1) > clip_eps),
    }


def ppo_loss(params: dict, apply: PolicyApply, batch: Batch, cfg: PPOConfig,
             lambda_kcs: float = 0.0) -> tuple[jax.Array, dict[str, jax.Array]]:
    """L = −clipped surrogate + c_v·(value loss) − c_e·entropy + λ_k·L_kcs; [] and metrics."""
    dist, value = apply(params, batch.obs)
    return ppo_objective(dist, value, batch, cfg, lambda_kcs)


def ppo_objective(dist: DiagNormal, value: jax.Array, batch: Batch, cfg: PPOConfig,
                  lambda_kcs: float = 0.0) -> tuple[jax.Array, dict[str, jax.Array]]:
    """`ppo_loss` given the policy's outputs on the batch (dist [N, A], value [N])."""
    adv = batch.advantage
    if cfg.normalize_advantages:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    terms = policy_terms(dist, batch, adv, cfg.clip_eps)
    value_loss = 0.5 * jnp.mean((value - batch.target) ** 2)
    loss = (terms["policy_loss"] + cfg.value_coef * value_loss
            - cfg.entropy_coef * terms["entropy"] + lambda_kcs * terms["loss_kcs"])
    return loss, {"loss": loss, "value_loss": value_loss, **terms}


def masked_mean(x: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean of x where mask (0 where the mask is empty); [N], [N] -> []."""
    m = mask.astype(x.dtype)
    return jnp.sum(x * m) / jnp.maximum(jnp.sum(m), 1.0)


def explained_variance(pred: jax.Array, target: jax.Array) -> jax.Array:
    """1 − Var[target − pred] / Var[target]; [N], [N] -> []."""
    return 1.0 - jnp.var(target - pred) / (jnp.var(target) + 1e-8)
