"""`Trainer(cfg)`: one jitted training iteration (rollout → advantages → minibatch epochs) for
PPO or GRPO on one task, with the SAGE switches. Python only runs the outer loop (train.py)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import optax

from sage_jax.algos import grpo, ppo
from sage_jax.algos.gae import gae
from sage_jax.algos.rollout import Transition, rollout
from sage_jax.policy import state_policy
from sage_jax.policy.vla import VLA, VLAConfig
from sage_jax.sim import tasks
from sage_jax.types import PyTreeNode

ALGOS = ("ppo", "grpo")


@dataclasses.dataclass(frozen=True)
class SageConfig:
    """SAGE switches: the concept reward (else `sparse`: success only) and λ_k·L_kcs."""

    reward: str = "concept"
    kcs: bool = True
    lambda_kcs: float = 0.5


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything one training run needs (typed, frozen; built from the Hydra config)."""

    task: str = "drawer"
    algo: str = "ppo"
    seed: int = 0
    num_envs: int = 64
    total_steps: int = 1_000_000
    env: dict = dataclasses.field(default_factory=dict)
    sage: SageConfig = SageConfig()
    ppo: ppo.PPOConfig = ppo.PPOConfig()
    grpo: grpo.GRPOConfig = grpo.GRPOConfig()
    policy: state_policy.StatePolicyConfig = state_policy.StatePolicyConfig()
    vla: VLAConfig = VLAConfig()

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise ValueError(f"algo '{self.algo}' unknown; allowed: {ALGOS}")
        if self.num_envs < 1 or self.total_steps < 1:
            raise ValueError("num_envs and total_steps must be >= 1")
        if self.algo == "grpo":
            grpo.check_groups(self.num_envs, self.grpo.group_size)


class RunnerState(PyTreeNode):
    """The whole training state carried from one iteration to the next."""

    params: dict
    opt_state: tuple
    env_state: object
    key: jax.Array
    iteration: jax.Array


class Trainer:
    """Builds the env, policy and optimiser for a TrainConfig; `iteration` is pure and jitted."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        reward = {"mode": "sparse"} if cfg.sage.reward == "sparse" else {"mode": "concept"}
        self.env = tasks.make(cfg.task, reward=reward, **cfg.env)
        self.algo_cfg = cfg.ppo if cfg.algo == "ppo" else cfg.grpo
        self.rollout_steps = (cfg.ppo.rollout_steps if cfg.algo == "ppo"
                              else self.env.config.episode_steps)
        self.steps_per_iteration = cfg.num_envs * self.rollout_steps
        self.num_iterations = max(1, cfg.total_steps // self.steps_per_iteration)
        a = self.algo_cfg
        updates = self.num_iterations * a.epochs * a.minibatches
        lr = (optax.linear_schedule(a.learning_rate, 0.0, updates) if a.anneal_lr
              else a.learning_rate)
        self.optimizer = optax.chain(optax.clip_by_global_norm(a.max_grad_norm),
                                     optax.adam(lr, eps=1e-5))
        self.lambda_kcs = cfg.sage.lambda_kcs if cfg.sage.kcs else 0.0
        sizes = self.env.observation_size
        if cfg.policy.kind == "vla":
            self.vla = VLA(cfg.vla, self.env.task.instruction, sizes, self.env.action_size)
            self._init_params = self.vla.init
            self.apply = self._vla_apply
        else:
            obs_dim = sum(sizes[k][0] for k in state_policy.STATE_KEYS)
            self._init_params = lambda k: state_policy.init(k, obs_dim, self.env.action_size,
                                                            cfg.policy)
            self.apply = state_policy.apply

    def _vla_apply(self, params: dict, obs: dict[str, jax.Array]):
        """The VLA on a batch of observations [N, ...]: (distribution [N, A], value [N])."""
        dist, value, _ = jax.vmap(self.vla.apply, in_axes=(None, 0))(params, obs)
        return dist, value

    def init(self, key: jax.Array) -> RunnerState:
        """Fresh parameters, optimiser state and envs."""
        k_params, k_env, key = jax.random.split(key, 3)
        params = self._init_params(k_params)
        env_state = jax.vmap(self.env.reset)(self._reset_keys(k_env))
        return RunnerState(params=params, opt_state=self.optimizer.init(params),
                           env_state=env_state, key=key, iteration=jnp.zeros((), jnp.int32))

    def _reset_keys(self, key: jax.Array) -> jax.Array:
        if self.cfg.algo == "grpo":
            return grpo.group_keys(key, self.cfg.num_envs, self.cfg.grpo.group_size)
        return jax.random.split(key, self.cfg.num_envs)

    def iteration(self, runner: RunnerState) -> tuple[RunnerState, dict[str, jax.Array]]:
        """One iteration: rollout, advantages, `epochs` × `minibatches` gradient steps."""
        key, k_roll, k_reset, k_update = jax.random.split(runner.key, 4)
        env_state = runner.env_state
        if self.cfg.algo == "grpo":
            # Every group restarts together on one fresh object: returns are comparable.
            env_state = jax.vmap(self.env.reset)(self._reset_keys(k_reset))
        with jax.named_scope("rollout"):
            env_state, traj, last_value = rollout(self.env, self.apply, runner.params,
                                                  env_state, k_roll, self.rollout_steps)
        with jax.named_scope("advantages"):
            advantage, target = self._advantages(traj, last_value)
        batch = ppo.Batch(obs=traj.obs, action=traj.action, log_prob=traj.log_prob,
                          advantage=advantage, target=target, value=traj.value,
                          v_star=traj.v_star, kcs_mask=traj.kcs_mask)
        batch = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), batch)
        with jax.named_scope("update"):
            params, opt_state, loss_metrics = self._update(runner.params, runner.opt_state,
                                                           batch, k_update)
        metrics = {**loss_metrics, **self._rollout_metrics(traj)}
        if self.cfg.algo == "ppo":
            metrics["explained_variance"] = ppo.explained_variance(batch.value, batch.target)
        runner = RunnerState(params=params, opt_state=opt_state, env_state=env_state, key=key,
                             iteration=runner.iteration + 1)
        return runner, metrics

    def _advantages(self, traj: Transition, last_value: jax.Array):
        if self.cfg.algo == "ppo":
            c = self.cfg.ppo
            return gae(traj.reward, traj.value, traj.done, traj.truncated, last_value,
                       c.gamma, c.gae_lambda)
        returns = jnp.sum(traj.reward, axis=0)  # R_i of each trajectory [B]
        adv = grpo.group_advantages(returns, self.cfg.grpo.group_size, self.cfg.grpo.eps)
        adv = jnp.broadcast_to(adv, traj.reward.shape)
        return adv, jnp.zeros_like(adv)

    def _loss(self, params, batch):
        if self.cfg.algo == "ppo":
            return ppo.ppo_loss(params, self.apply, batch, self.cfg.ppo, self.lambda_kcs)
        return grpo.grpo_loss(params, self.apply, batch, self.cfg.grpo, None, self.lambda_kcs)

    def _update(self, params, opt_state, batch: ppo.Batch, key: jax.Array):
        a = self.algo_cfg
        n = batch.action.shape[0]
        size = n // a.minibatches
        grad_fn = jax.value_and_grad(self._loss, has_aux=True)

        def minibatch_step(carry, mb):
            params, opt_state = carry
            (_, metrics), grads = grad_fn(params, mb)
            updates, opt_state = self.optimizer.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), metrics

        def epoch(carry, k):
            perm = jax.random.permutation(k, n)[: size * a.minibatches]
            shuffled = jax.tree.map(
                lambda x: x[perm].reshape(a.minibatches, size, *x.shape[1:]), batch)
            return jax.lax.scan(minibatch_step, carry, shuffled)

        (params, opt_state), metrics = jax.lax.scan(epoch, (params, opt_state),
                                                    jax.random.split(key, a.epochs))
        return params, opt_state, jax.tree.map(jnp.mean, metrics)

    @staticmethod
    def _rollout_metrics(traj: Transition) -> dict[str, jax.Array]:
        """Mean of every reward term per step, and success over the episodes that finished."""
        out = {f"reward/{k}": jnp.mean(v) for k, v in traj.metrics.items()}
        done = traj.done.astype(jnp.float32)
        finished = jnp.sum(done)
        out["episodes"] = finished
        out["success"] = jnp.where(
            finished > 0, jnp.sum(traj.metrics["episode_success"] * done) / finished, jnp.nan)
        return out
