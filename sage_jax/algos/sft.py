"""SFT warm-up on the scripted expert (docs/architecture.md, "Training protocol": SFT on
demonstrations, then PPO/GRPO), DAgger-style: the executed action comes from the (noisy) expert with
probability β and from the student otherwise, β decaying from 1 to 0; every visited state is
labelled with the expert's clean action, so the student learns to recover from its own mistakes."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.algos import rollout
from sage_jax.algos.config import SFTConfig
from sage_jax.algos.demos import ScriptedExpert
from sage_jax.algos.gae import gae
from sage_jax.algos.ppo import masked_mean
from sage_jax.algos.rollout import GuideFn, Policy, PolicyApply
from sage_jax.guidance.losses import kcs_loss
from sage_jax.nn.distributions import DiagNormal
from sage_jax.sim.env import ArticulationEnv, State
from sage_jax.types import PyTreeNode


class Demo(PyTreeNode):
    """One control step of B envs (stacked to [T, B, ...]): the observation, the expert's clean
    action there (the label), the discounted return-to-go (the value target), v* and the L_kcs
    mask; reward, done and metrics of the executed action."""

    obs: dict[str, jax.Array]
    label: jax.Array
    target: jax.Array
    v_star: jax.Array
    kcs_mask: jax.Array
    reward: jax.Array
    done: jax.Array
    truncated: jax.Array
    metrics: dict[str, jax.Array]


def expert_share(iteration: jax.Array, cfg: SFTConfig) -> jax.Array:
    """β for a warm-up iteration: 1 at the start, 0 from `expert_fraction` of the way on; []."""
    horizon = max(1.0, cfg.expert_fraction * cfg.iterations)
    return jnp.clip(1.0 - jnp.asarray(iteration, jnp.float32) / horizon, 0.0, 1.0)


def mixture(expert: ScriptedExpert, apply: PolicyApply, beta: jax.Array, noise: float,
            student_mean: bool | jax.Array = False, expert_envs: int | jax.Array = 0) -> Policy:
    """The β-mixture of the (noisy) expert and the student (its sample, or its mean where
    `student_mean`), the first `expert_envs` envs driven by the expert alone; each decision
    carries the expert's clean action as the label."""
    def decide(params: dict, state: State, key: jax.Array) -> dict[str, jax.Array]:
        k_student, k_noise, k_mix = jax.random.split(key, 3)
        label = jax.vmap(expert.act)(state)
        dist, _ = apply(params, state.obs)
        noisy = label + noise * jax.random.normal(k_noise, label.shape)
        expert_only = jnp.arange(label.shape[0]) < expert_envs
        use_expert = expert_only | (jax.random.uniform(k_mix, label.shape[:1]) < beta)
        student = jnp.where(student_mean, dist.mean, dist.sample(k_student))
        return {"action": jnp.where(use_expert[:, None], noisy, student), "label": label}
    return decide


def collect(env: ArticulationEnv, expert: ScriptedExpert, apply: PolicyApply, params: dict,
            state: State, key: jax.Array, length: int, beta: jax.Array, noise: float,
            gamma: float, guide: GuideFn | None = None,
            student_mean: bool | jax.Array = False,
            expert_envs: int | jax.Array = 0, kcs_until_goal: bool = False
            ) -> tuple[State, Demo]:
    """Roll out the `mixture` for `length` steps from a batched state [B] (guided as
    rollout.start gives it); returns the final state and the labelled steps [T, B, ...]."""
    policy = mixture(expert, apply, beta, noise, student_mean, expert_envs)
    state, steps, _ = rollout.run(env, policy, params, state, key, length, guide,
                                  kcs_until_goal=kcs_until_goal)
    # Discounted return-to-go: GAE with V = 0 and λ = 1 (truncation bootstraps with V = 0).
    zeros = jnp.zeros_like(steps.reward)
    _, returns = gae(steps.reward, zeros, steps.done, steps.truncated, zeros[0], gamma, 1.0)
    return state, Demo(obs=steps.obs, label=steps.decision["label"], target=returns,
                       v_star=steps.v_star, kcs_mask=steps.kcs_mask, reward=steps.reward,
                       done=steps.done, truncated=steps.truncated, metrics=steps.metrics)


def sft_loss(params: dict, apply: PolicyApply, demo: Demo, value_coef: float = 0.0,
             lambda_kcs: float = 0.0) -> tuple[jax.Array, dict[str, jax.Array]]:
    """L = −log π(a_expert | o) + c_v·(value loss) + λ_k·L_kcs on a flat batch [N]; [] and
    metrics. The likelihood fits the log-std too: RL then starts exploring at the scale of
    the imitation error."""
    dist, value = apply(params, demo.obs)
    return sft_objective(dist, value, demo, value_coef, lambda_kcs)


def sft_objective(dist: DiagNormal, value: jax.Array, demo: Demo, value_coef: float = 0.0,
                  lambda_kcs: float = 0.0) -> tuple[jax.Array, dict[str, jax.Array]]:
    """`sft_loss` given the policy's outputs on the batch (dist [N, A], value [N])."""
    terms = imitation_terms(dist, demo.label, demo.v_star, demo.kcs_mask)
    value_loss = 0.5 * jnp.mean((value - demo.target) ** 2)
    loss = terms["loss_bc"] + value_coef * value_loss + lambda_kcs * terms["loss_kcs"]
    return loss, {"loss": loss, "value_loss": value_loss, **terms}


def imitation_terms(dist: DiagNormal, label: jax.Array, v_star: jax.Array,
                    kcs_mask: jax.Array) -> dict[str, jax.Array]:
    """−log π(label | o), L_kcs (eq. 4) of the mean's translation where the mask holds, and
    diagnostics, on a flat batch (dist and label [N, A], v* [N, 3], mask [N]); {name: []}."""
    return {"loss_bc": -jnp.mean(dist.log_prob(label)),
            "loss_kcs": masked_mean(kcs_loss(dist.mean[..., :3], v_star), kcs_mask),
            "action_mse": jnp.mean((dist.mean - label) ** 2),
            "entropy": jnp.mean(dist.entropy())}
