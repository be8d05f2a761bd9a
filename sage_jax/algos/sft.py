"""SFT warm-up on the scripted expert (DESIGN "Training protocol": SFT on demonstrations, then
PPO/GRPO), DAgger-style: the executed action comes from the (noisy) expert with probability β
and from the student otherwise, β decaying from 1 to 0; every visited state is labelled with the
expert's clean action, so the student learns to recover from its own mistakes."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from sage_jax.algos.demos import ScriptedExpert
from sage_jax.algos.gae import gae
from sage_jax.algos.ppo import masked_mean
from sage_jax.algos.rollout import GuideFn, PolicyApply, guided
from sage_jax.guidance.losses import kcs_loss
from sage_jax.nn.distributions import DiagNormal
from sage_jax.sim.env import ArticulationEnv, State
from sage_jax.types import PyTreeNode

WARMUPS = ("none", "sft")
STUDENT_ACTIONS = ("sample", "mean")


@dataclasses.dataclass(frozen=True)
class SFTConfig:
    """`iterations` warm-up iterations of one episode per env each; β (the expert's share of
    executed actions) decays linearly to 0 over the first `expert_fraction` of them; Gaussian
    `expert_noise` on the expert's executed actions widens the states it visits; the student
    executes a sample of its Gaussian or (`student_action=mean`) its mean. The expert drives
    `expert_envs` (a fraction) of the envs throughout: its own states stay in every
    iteration's data, as DAgger's aggregate dataset keeps them, and the student does not
    forget them while it trains on its own states."""

    iterations: int = 40
    epochs: int = 8
    minibatches: int = 4
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0
    expert_noise: float = 0.1
    expert_fraction: float = 0.5
    student_action: str = "sample"
    expert_envs: float = 0.0

    def __post_init__(self):
        if self.iterations < 0 or self.epochs < 1 or self.minibatches < 1:
            raise ValueError("sft iterations must be >= 0, epochs and minibatches >= 1")
        if not 0.0 < self.expert_fraction <= 1.0:
            raise ValueError(f"sft expert_fraction must be in (0, 1], got {self.expert_fraction}")
        if not 0.0 <= self.expert_envs < 1.0:
            raise ValueError(f"sft expert_envs must be in [0, 1), got {self.expert_envs}")
        if self.student_action not in STUDENT_ACTIONS:
            raise ValueError(f"sft student_action '{self.student_action}' unknown; allowed: "
                             f"{STUDENT_ACTIONS}")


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


def collect(env: ArticulationEnv, expert: ScriptedExpert, apply: PolicyApply, params: dict,
            state: State, key: jax.Array, length: int, beta: jax.Array, noise: float,
            gamma: float, guide: GuideFn | None = None,
            student_mean: bool | jax.Array = False,
            expert_envs: int | jax.Array = 0) -> tuple[State, Demo]:
    """Roll out the β-mixture of expert and student (its sample, or its mean where
    `student_mean`) for `length` steps from a batched state [B], the first `expert_envs` envs
    driven by the expert alone (guided by the concept expert where `guide` is given, as in
    rollout.py); returns the final state and the labelled steps [T, B, ...]."""
    step = jax.vmap(env.step)
    label_fn = jax.vmap(expert.act)
    kcs_target = jax.vmap(env.kcs_target)

    def body(carry, _):
        state, key = carry
        key, k_student, k_noise, k_mix = jax.random.split(key, 4)
        state = guided(guide, params, state)  # at the top: F_VLA is shared with the student
        label = label_fn(state)
        dist, _ = apply(params, state.obs)
        noisy = label + noise * jax.random.normal(k_noise, label.shape)
        expert_only = jnp.arange(label.shape[0]) < expert_envs
        use_expert = expert_only | (jax.random.uniform(k_mix, label.shape[:1]) < beta)
        student = jnp.where(student_mean, dist.mean, dist.sample(k_student))
        action = jnp.where(use_expert[:, None], noisy, student)
        nxt = step(state, action)
        v_star, engaged = kcs_target(state.data, state.info)
        demo = Demo(obs=state.obs, label=label, target=jnp.zeros_like(nxt.reward),
                    v_star=v_star, kcs_mask=engaged, reward=nxt.reward, done=nxt.done,
                    truncated=nxt.truncated, metrics=nxt.metrics)
        return (nxt, key), demo

    (state, _), demo = jax.lax.scan(body, (state, key), None, length=length)
    # Discounted return-to-go: GAE with V = 0 and λ = 1 (truncation bootstraps with V = 0).
    zeros = jnp.zeros_like(demo.reward)
    _, returns = gae(demo.reward, zeros, demo.done, demo.truncated, zeros[0], gamma, 1.0)
    return state, demo.replace(target=returns)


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
    bc = -jnp.mean(dist.log_prob(demo.label))
    value_loss = 0.5 * jnp.mean((value - demo.target) ** 2)
    kcs = masked_mean(kcs_loss(dist.mean[..., :3], demo.v_star), demo.kcs_mask)
    loss = bc + value_coef * value_loss + lambda_kcs * kcs
    return loss, {"loss": loss, "loss_bc": bc, "value_loss": value_loss, "loss_kcs": kcs,
                  "action_mse": jnp.mean((dist.mean - demo.label) ** 2),
                  "entropy": jnp.mean(dist.entropy())}
