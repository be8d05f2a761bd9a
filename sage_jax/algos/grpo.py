"""GRPO: groups of G envs start from the identical object and state; each trajectory's
advantage is its return standardised within its group, broadcast over its steps (or, with
`algo.advantage=split` / `split_group`, the success part so and the dense part centred over
the whole batch / within its group; with `algo.balance_parts`, each target part's advantages
at the batch's RMS); a clipped ratio objective, an optional KL to a frozen
reference policy (β, default 0), no critic."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.algos.config import GRPOConfig, check_groups
from sage_jax.algos.ppo import Batch, policy_terms
from sage_jax.algos.rollout import PolicyApply
from sage_jax.nn.distributions import DiagNormal


def group_keys(key: jax.Array, num_envs: int, group_size: int) -> jax.Array:
    """Reset keys [B, 2] where each consecutive run of `group_size` envs shares one key."""
    check_groups(num_envs, group_size)
    keys = jax.random.split(key, num_envs // group_size)
    return jnp.repeat(keys, group_size, axis=0)


def group_advantages(returns: jax.Array, group_size: int, eps: float = 1e-6) -> jax.Array:
    """(R_i − mean_group) / (std_group + ε) for returns [B] in consecutive groups -> [B]."""
    r = returns.reshape(-1, group_size)
    adv = (r - r.mean(axis=1, keepdims=True)) / (r.std(axis=1, keepdims=True) + eps)
    return adv.reshape(-1)


def split_advantages(success_returns: jax.Array, dense_returns: jax.Array, group_size: int,
                     eps: float = 1e-6, centre_dense_in_group: bool = False) -> jax.Array:
    """The success part of the returns standardised within its group plus the dense part
    centred in its own units, so that a group where no one succeeds is ranked by the guidance
    at the scale its weights give it (λ_shape, α), not blown up to unit advantages; [B], [B]
    -> [B]. The dense part is centred over the whole batch, or with `centre_dense_in_group`
    on its group's mean, which keeps a between-group offset (one part's dense returns above
    another's, on a task with several) out of every advantage of the lower group."""
    if centre_dense_in_group:
        baseline = jnp.repeat(dense_returns.reshape(-1, group_size).mean(axis=1), group_size)
    else:
        baseline = dense_returns.mean()
    return group_advantages(success_returns, group_size, eps) + dense_returns - baseline


def balance_parts(advantage: jax.Array, part: jax.Array, num_parts: int,
                  eps: float = 1e-6) -> jax.Array:
    """`advantage` [B] with each target part's trajectories (`part` [B], an index below
    `num_parts`) rescaled so that their RMS is the whole batch's: every part then carries the
    same share of the gradient per trajectory, however small its returns' spread; [B]."""
    squared = advantage ** 2
    rms = jnp.sqrt(jnp.mean(squared))
    one_hot = part[:, None] == jnp.arange(num_parts)  # [B, P]
    count = jnp.maximum(jnp.sum(one_hot, axis=0), 1)
    part_rms = jnp.sqrt(jnp.sum(jnp.where(one_hot, squared[:, None], 0.0), axis=0) / count)
    return advantage * (rms / (part_rms + eps))[part]


def all_fail_diagnostics(episode_success: jax.Array, advantage: jax.Array, group_size: int
                         ) -> dict[str, jax.Array]:
    """The fraction of groups where no episode succeeded, and the mean |advantage| inside them
    (NaN where there are none); [B], [B] -> {name: []}."""
    failed = jnp.all(episode_success.reshape(-1, group_size) == 0, axis=1)
    scale = jnp.mean(jnp.abs(advantage.reshape(-1, group_size)), axis=1)
    count = jnp.sum(failed)
    return {"all_fail_groups": jnp.mean(failed.astype(jnp.float32)),
            "all_fail_advantage": jnp.where(count > 0, jnp.sum(jnp.where(failed, scale, 0.0))
                                            / jnp.maximum(count, 1), jnp.nan)}


def grpo_loss(params: dict, apply: PolicyApply, batch: Batch, cfg: GRPOConfig,
              ref_params: dict | None = None,
              lambda_kcs: float = 0.0) -> tuple[jax.Array, dict[str, jax.Array]]:
    """L = −clipped surrogate + β·KL(π ‖ π_ref) − c_e·entropy + λ_k·L_kcs; [] and metrics."""
    dist, _ = apply(params, batch.obs)
    return grpo_objective(dist, reference_dist(apply, ref_params, batch.obs, cfg), batch, cfg,
                          lambda_kcs)


def reference_dist(apply: PolicyApply, ref_params: dict | None, obs: dict[str, jax.Array],
                   cfg: GRPOConfig) -> DiagNormal | None:
    """The frozen reference policy's distribution on obs [N, A], where the loss has a KL."""
    if ref_params is None or cfg.kl_beta <= 0:
        return None
    return apply(jax.lax.stop_gradient(ref_params), obs)[0]


def grpo_objective(dist: DiagNormal, ref_dist: DiagNormal | None, batch: Batch,
                   cfg: GRPOConfig, lambda_kcs: float = 0.0
                   ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """`grpo_loss` given the policy's distribution on the batch [N, A] (and the reference's)."""
    terms = policy_terms(dist, batch, batch.advantage, cfg.clip_eps)
    kl_ref = jnp.zeros(()) if ref_dist is None else jnp.mean(dist.kl(ref_dist))
    loss = (terms["policy_loss"] + cfg.kl_beta * kl_ref - cfg.entropy_coef * terms["entropy"]
            + lambda_kcs * terms["loss_kcs"])
    return loss, {"loss": loss, "kl_ref": kl_ref, **terms}
