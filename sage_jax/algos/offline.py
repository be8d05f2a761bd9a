"""The paper's offline variants on recorded datasets (docs/datasets.md): SAGE-SFT (the
dataset's actions by likelihood + λ_k·L_kcs) and SAGE-CQL (CQL(H) with a SAC actor on r_t
recomputed from the recorded concept parameters, so the reward weights of `sage.reward` and of
a sweep apply offline too). `OfflineTrainer` has the interface the loop and a population use:
`init`, `iteration(runner, data)` — `updates_per_iteration` gradient steps on uniformly drawn
minibatches, then one closed-loop episode of every env acting with the policy's mode, whose
success is the iteration's — with the dataset an argument of the jitted program, not a
constant baked into it."""

from __future__ import annotations

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sage_jax import tasks
from sage_jax.algos import rollout
from sage_jax.algos.config import CQLConfig, TrainConfig, hyper_of
from sage_jax.algos.ppo import masked_mean
from sage_jax.algos.sft import imitation_terms
from sage_jax.algos.trainer import (
    RunnerState,
    adam,
    rollout_metrics,
    with_learning_rate,
    with_reward_weights,
)
from sage_jax.guidance.losses import kcs_loss
from sage_jax.guidance.rewards import recorded_terms
from sage_jax.io.dataset import Dataset, DatasetError
from sage_jax.nn import layers, normalize
from sage_jax.nn.distributions import TanhNormal
from sage_jax.policy import state_policy
from sage_jax.sim.env import EnvConfig
from sage_jax.types import PyTreeNode

CONCEPT_KEYS = ("tcp_pos", "tcp_quat", "q", "q0", "joint_range", "grasp_pos", "grasp_quat")
# The env settings a recorded action means the same under (the cameras only add images; the
# engine steps the same model).
IGNORED_ENV_KEYS = ("camera", "camera_width", "camera_height", "wrist_camera", "object_points",
                    "impl")
LOG_STD_RANGE = (-5.0, 2.0)  # the SAC actor's log-std, squashed into this range


class Transitions(PyTreeNode):
    """Recorded control steps, flat [N, ...]: the state observation acted on and the one after,
    the action, whether the step ended the episode by termination (not the time limit) or at
    all, the step's success and latched success, v*, the L_kcs mask (the gripper holds the
    part) and whether the episode had reached its goal before the step, and the concept
    parameters R_AC is computed from (`CONCEPT_KEYS`)."""

    obs: dict[str, jax.Array]
    next_obs: dict[str, jax.Array]
    action: jax.Array
    terminal: jax.Array
    final: jax.Array
    success: jax.Array
    episode_success: jax.Array
    v_star: jax.Array
    kcs_mask: jax.Array
    reached: jax.Array
    concept: dict[str, jax.Array]


def load(paths: tuple[str, ...], task: str, env_config: dict) -> Transitions:
    """The transitions of every dataset folder in `paths`, joined; each must be of `task`,
    recorded under the same env settings (but the cameras) and hold the arrays used here. A
    setting the dataset's metadata lacks (recorded before the setting existed) was its default."""
    defaults = dataclasses.asdict(EnvConfig())
    parts = []
    for path in paths:
        data = Dataset(path)
        if data.meta.get("task") != task:
            raise DatasetError(f"{path}: recorded on task '{data.meta.get('task')}', this run "
                               f"trains '{task}'")
        recorded = data.meta.get("env", {})
        recorded = {k: recorded.get(k, defaults.get(k)) for k in env_config}
        differ = sorted(k for k, v in env_config.items()
                        if k not in IGNORED_ENV_KEYS and recorded[k] != v)
        if differ:
            raise DatasetError(f"{path}: recorded with other env settings: "
                               + ", ".join(f"env.{k}={recorded[k]!r} (this run: "
                                           f"{env_config[k]!r})" for k in differ))
        needed = [f"{prefix}/{k}" for prefix in ("obs", "next_obs")
                  for k in state_policy.STATE_KEYS]
        needed += ["action", "done", "truncated", "v_star", "kcs_mask", "metric/success",
                   "metric/episode_success", *(f"concept/{k}" for k in CONCEPT_KEYS)]
        missing = [k for k in needed if k not in data.meta["arrays"]]
        if missing:
            raise DatasetError(f"{path} lacks the arrays {missing} (record it with "
                               f"python -m sage_jax.data.record)")
        rollouts = data.rollouts()
        rollouts["reached"] = reached_before(rollouts["metric/episode_success"],
                                             rollouts["done"])
        parts.append({k: rollouts[k].reshape(-1, *rollouts[k].shape[2:])
                      for k in (*needed, "reached")})
    joined = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    done, truncated = joined["done"].astype(bool), joined["truncated"].astype(bool)
    return Transitions(
        obs={k: jnp.asarray(joined[f"obs/{k}"]) for k in state_policy.STATE_KEYS},
        next_obs={k: jnp.asarray(joined[f"next_obs/{k}"]) for k in state_policy.STATE_KEYS},
        action=jnp.asarray(joined["action"]), terminal=jnp.asarray(done & ~truncated),
        final=jnp.asarray(done), success=jnp.asarray(joined["metric/success"], jnp.float32),
        episode_success=jnp.asarray(joined["metric/episode_success"], jnp.float32),
        v_star=jnp.asarray(joined["v_star"]), kcs_mask=jnp.asarray(joined["kcs_mask"]),
        reached=jnp.asarray(joined["reached"]),
        concept={k: jnp.asarray(joined[f"concept/{k}"]) for k in CONCEPT_KEYS})


def reached_before(episode_success: np.ndarray, done: np.ndarray) -> np.ndarray:
    """Whether each step's episode had reached its goal before the step: the latched success
    recorded after the step before, within the same episode; [R, T] x2 -> [R, T] bool."""
    reached = np.zeros(episode_success.shape, bool)
    reached[:, 1:] = (episode_success[:, :-1] > 0) & ~done[:, :-1].astype(bool)
    return reached


def sample(data, key: jax.Array, size: int):
    """`size` rows drawn uniformly with replacement from a pytree of [N, ...] arrays (the
    transitions, and what goes with them); [size, ...]."""
    indices = jax.random.randint(key, (size,), 0, jax.tree.leaves(data)[0].shape[0])
    return jax.tree.map(lambda x: x[indices], data)


def returns_to_go(reward: jax.Array, final: jax.Array, gamma: float) -> jax.Array:
    """The discounted return from each step to its episode's last recorded step, G_t = r_t +
    γ·(1 − final_t)·G_{t+1}, over transitions stored episode by episode in time order;
    [N] x2 -> [N]."""
    # The affine maps G ↦ r_t + c_t·G compose associatively: (c, r) ∘ (c', r') = (c·c', r + c·r').
    def compose(later, earlier):
        return earlier[0] * later[0], earlier[1] + earlier[0] * later[1]

    decay = gamma * (1.0 - final.astype(reward.dtype))
    return jax.lax.associative_scan(compose, (decay, reward), reverse=True)[1]


def rewards(env, data: Transitions) -> jax.Array:
    """r_t of each transition under `env`'s reward config, from its concept parameters; [N]."""
    terms = jax.vmap(lambda c, s, e, f: recorded_terms(env.reward.config, env.task.goal_sign,
                                                       c, s, e, f))(
        data.concept, data.success, data.episode_success, data.final)
    return terms["reward"]


# --- the SAC actor and the twin Q networks of CQL -------------------------------------------

def actor_init(key: jax.Array, obs_dim: int, action_dim: int, hidden: tuple[int, ...]) -> dict:
    """An MLP from the normalised state to the tanh-Gaussian's mean and log-std [2A]."""
    return layers.mlp_init(key, (obs_dim, *hidden, 2 * action_dim), final_scale=0.01)


def actor(params: dict, x: jax.Array) -> TanhNormal:
    """The actor's distribution at normalised states [N, D]; [N, A]."""
    mean, raw = jnp.split(layers.mlp(params, x), 2, axis=-1)
    lo, hi = LOG_STD_RANGE
    return TanhNormal(mean=mean, log_std=lo + 0.5 * (hi - lo) * (jnp.tanh(raw) + 1.0))


def critic_init(key: jax.Array, obs_dim: int, action_dim: int, hidden: tuple[int, ...],
                ensemble: int = 2) -> dict:
    """`ensemble` Q MLPs stacked on a leading axis, each (state, action) -> []."""
    return jax.vmap(lambda k: layers.mlp_init(k, (obs_dim + action_dim, *hidden, 1)))(
        jax.random.split(key, ensemble))


def q_values(params: dict, x: jax.Array, action: jax.Array) -> jax.Array:
    """Every ensemble member's Q(s, a); x [..., D], action [..., A] -> [E, ...]."""
    xa = jnp.concatenate([x, action], axis=-1)
    return jax.vmap(lambda p: layers.mlp(p, xa)[..., 0])(params)


def cql_penalty(q_data: jax.Array, q_uniform: jax.Array, log_density_uniform: float,
                q_policy: jax.Array, log_prob_policy: jax.Array) -> jax.Array:
    """CQL(H)'s gap per ensemble member: mean over states of log Σ exp over the sampled
    actions of Q − log density (uniform and policy actions, importance-weighted), less the
    dataset action's Q; q_data [E, N], q_uniform [E, K, N], q_policy [E, K', N],
    log_prob_policy [K', N] -> [E]."""
    weighted = jnp.concatenate([q_uniform - log_density_uniform,
                                q_policy - log_prob_policy[None]], axis=1)
    return jnp.mean(jax.scipy.special.logsumexp(weighted, axis=1) - q_data, axis=-1)


def cql_losses(params: dict, batch: Transitions, reward: jax.Array, key: jax.Array,
               cfg: CQLConfig, lambda_kcs: jax.Array | float, target_entropy: float,
               reference: jax.Array | None = None) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The critic's TD + CQL loss, the actor's SAC loss (+ λ_k·L_kcs on its mean translation),
    the temperature's and (with `lagrange`) the multiplier's losses, summed: each part's
    gradient reaches only its own parameters; [] and metrics. `reference` [N] (Cal-QL's
    V^μ(s), the data's return-to-go) floors the policy actions' Q inside the penalty."""
    x = state_policy.normalized_state(params, batch.obs)
    x_next = state_policy.normalized_state(params, batch.next_obs)
    stop = jax.lax.stop_gradient
    k_pi, k_next, k_uniform, k_cur, k_later = jax.random.split(key, 5)
    alpha = jnp.exp(params["log_alpha"])

    # Actor (SAC): maximise min_i Q_i(s, a) − α·log π(a | s), the critic held fixed.
    dist = actor(params["actor"], x)
    a_pi, log_pi = dist.sample_and_log_prob(k_pi)
    q_pi = jnp.min(q_values(stop(params["critic"]), x, a_pi), axis=0)
    loss_kcs = masked_mean(kcs_loss(dist.mode()[..., :3], batch.v_star), batch.kcs_mask)
    actor_loss = jnp.mean(stop(alpha) * log_pi - q_pi) + lambda_kcs * loss_kcs
    alpha_loss = -jnp.mean(params["log_alpha"] * stop(log_pi + target_entropy))

    # Critic: TD toward r + γ·(1 − terminal)·min_i Q̄_i(s', a'), a' ~ π(s'), plus CQL(H).
    frozen = stop(params["actor"])
    a_next, _ = actor(frozen, x_next).sample_and_log_prob(k_next)
    q_next = jnp.min(q_values(params["target"], x_next, a_next), axis=0)
    target = stop(reward + cfg.gamma * (1.0 - batch.terminal) * q_next)
    q_data = q_values(params["critic"], x, batch.action)
    td = jnp.sum(jnp.mean((q_data - target) ** 2, axis=-1))
    n, action_dim = batch.action.shape
    k = cfg.cql_samples
    uniform = jax.random.uniform(k_uniform, (k, n, action_dim), minval=-1.0, maxval=1.0)
    repeat = lambda z, times=k: jnp.broadcast_to(z, (times, *z.shape))  # noqa: E731
    a_cur, lp_cur = actor(frozen, repeat(x)).sample_and_log_prob(k_cur)
    a_later, lp_later = actor(frozen, repeat(x_next)).sample_and_log_prob(k_later)
    # Q at s of the uniform, π(s) and π(s') actions in one pass: [E, 3K, N].
    q_sampled = q_values(params["critic"], repeat(x, 3 * k),
                         jnp.concatenate([uniform, stop(a_cur), stop(a_later)]))
    q_policy = q_sampled[:, k:]
    if reference is not None:  # Cal-QL: no push below the behaviour policy's value
        q_policy = jnp.maximum(q_policy, reference)
    gap = cql_penalty(q_data, q_sampled[:, :k], action_dim * jnp.log(0.5), q_policy,
                      stop(jnp.concatenate([lp_cur, lp_later])))
    if cfg.lagrange:  # the multiplier rises while the gap exceeds target_gap
        multiplier = jnp.clip(jnp.exp(params["log_cql_multiplier"]), 0.0, 1e6)
        penalty = stop(multiplier) * cfg.cql_weight * (gap - cfg.target_gap)
        multiplier_loss = -jnp.sum(multiplier * cfg.cql_weight * stop(gap - cfg.target_gap))
    else:
        multiplier = jnp.ones(())
        penalty, multiplier_loss = cfg.cql_weight * gap, jnp.zeros(())
    critic_loss = td + jnp.sum(penalty)
    loss = critic_loss + actor_loss + alpha_loss + multiplier_loss
    return loss, {"loss": loss, "loss_td": td, "cql_gap": jnp.mean(gap),
                  "loss_actor": actor_loss, "loss_kcs": loss_kcs, "q_data": jnp.mean(q_data),
                  "q_target": jnp.mean(target), "temperature": alpha,
                  "cql_multiplier": multiplier, "entropy": -jnp.mean(log_pi),
                  "reward_mean": jnp.mean(reward)}


# --- the trainer ------------------------------------------------------------------------------

class OfflineTrainer:
    """Builds the env (for the closed-loop evaluation), the policy and the optimiser of an
    offline algorithm; `iteration(runner, data)` is pure and jitted, `inputs` is its data."""

    sft_iterations = 0  # no warm-up: the loop's iterations are all `iteration`

    def __init__(self, cfg: TrainConfig, mesh=None):
        self.cfg = cfg
        self.mesh = mesh
        self.algo_cfg = a = cfg.algo
        self.is_cql = isinstance(a, CQLConfig)
        self.env = tasks.make(cfg.task, reward=cfg.sage.reward, **dataclasses.asdict(cfg.env))
        self.guide = None
        self.num_iterations = a.updates // a.updates_per_iteration
        if self.num_iterations == 0:
            raise ValueError(f"algo.updates ({a.updates}) is less than one iteration "
                             f"(algo.updates_per_iteration = {a.updates_per_iteration})")
        self.steps_per_iteration = a.updates_per_iteration * a.batch_size
        self.hyper = hyper_of(cfg)
        # CQL clips each part's gradient on its own (`_update`), so its Adam clips nothing.
        self.optimizer = adam(a.learning_rate, float("inf") if self.is_cql else a.max_grad_norm)
        sizes = self.env.observation_size
        self.obs_dim = sum(sizes[k][0] for k in state_policy.STATE_KEYS)
        self.action_dim = self.env.action_size
        self.target_entropy = (-float(self.action_dim) if not self.is_cql
                               or a.target_entropy is None else a.target_entropy)
        self._data: Transitions | None = None

    @property
    def inputs(self) -> tuple[Transitions]:
        """The iteration's arguments beside the runner: the dataset (read on first use)."""
        if self._data is None:
            env = json.loads(json.dumps(dataclasses.asdict(self.env.config)))
            self._data = load(tuple(map(os.fspath, self.cfg.data)), self.cfg.task, env)
        return (self._data,)

    @property
    def total_iterations(self) -> int:
        """The run's iterations: `algo.updates` / `algo.updates_per_iteration`."""
        return self.num_iterations

    def env_steps(self, iterations: int) -> int:
        """Transitions drawn from the dataset by the first `iterations` iterations (the
        closed-loop evaluation's env steps are not training data)."""
        return iterations * self.steps_per_iteration

    def init_params(self, key: jax.Array) -> dict:
        """The policy's parameters (CQL: actor, twin critic, its target, the temperature and
        the multiplier) with empty state statistics (the first iteration takes the dataset's)."""
        policy = self.cfg.policy
        if not self.is_cql:
            return state_policy.init(key, self.obs_dim, self.action_dim, policy)
        k_actor, k_critic = jax.random.split(key)
        critic = critic_init(k_critic, self.obs_dim, self.action_dim, self.algo_cfg.hidden)
        return {"actor": actor_init(k_actor, self.obs_dim, self.action_dim, policy.hidden),
                "critic": critic, "target": critic, "log_alpha": jnp.zeros(()),
                "log_cql_multiplier": jnp.zeros(()),
                "obs_norm": normalize.running_stats_init(self.obs_dim)}

    def apply(self, params: dict, obs: dict[str, jax.Array]):
        """The policy on a batch of observations [N, ...]: (distribution [N, A], value [N];
        CQL's actor has no value: 0)."""
        if not self.is_cql:
            return state_policy.apply(params, obs)
        x = state_policy.normalized_state(params, obs)
        dist = actor(params["actor"], x)
        return dist, jnp.zeros(dist.mean.shape[:-1])

    def init(self, key: jax.Array, hyper: dict | None = None) -> RunnerState:
        """Fresh parameters and optimiser state; `hyper` (default: the config's) sets the
        sweepable keys ({key: []})."""
        hyper = {k: jnp.asarray(v, jnp.float32) for k, v in (hyper or self.hyper).items()}
        k_params, key = jax.random.split(key)
        params = self.init_params(k_params)
        opt_state = with_learning_rate(self.optimizer.init(params), hyper["algo.learning_rate"])
        return RunnerState(params=params, opt_state=opt_state, env_state=None, key=key,
                           iteration=jnp.zeros((), jnp.int32), hyper=hyper)

    def _loss(self, params: dict, batch: Transitions, hyper: dict, key: jax.Array,
              derived: dict[str, jax.Array] | None = None):
        """The algorithm's loss on a minibatch [N] (`derived`: the minibatch's rows of
        `per_transition`, which CQL reads); [] and metrics."""
        lambda_kcs = hyper["sage.lambda_kcs"] if self.cfg.sage.kcs else 0.0
        batch = batch.replace(kcs_mask=rollout.kcs_gate(batch.kcs_mask, batch.reached,
                                                        self.cfg.sage.kcs_until_goal))
        if self.is_cql:
            return cql_losses(params, batch, derived["reward"], key, self.algo_cfg, lambda_kcs,
                              self.target_entropy, derived.get("reference"))
        dist, _ = state_policy.apply(params, batch.obs)
        terms = imitation_terms(dist, batch.action, batch.v_star, batch.kcs_mask)
        loss = terms["loss_bc"] + lambda_kcs * terms["loss_kcs"]
        return loss, {"loss": loss, **terms}

    def _update(self, params: dict, opt_state, batch: Transitions, hyper: dict,
                key: jax.Array, derived: dict[str, jax.Array] | None = None):
        """One gradient step (and CQL's Polyak step of the target critic)."""
        grad_fn = jax.value_and_grad(self._loss, has_aux=True)
        (_, metrics), grads = grad_fn(params, batch, hyper, key, derived)
        if self.is_cql:  # the optimiser's clipping is per part: the critic's scale is its own
            clip = optax.clip_by_global_norm(self.algo_cfg.max_grad_norm)
            grads = {k: clip.update(g, optax.EmptyState())[0] for k, g in grads.items()}
        updates, opt_state = self.optimizer.update(grads, opt_state, params)
        params = optax.apply_updates(params, updates)
        if self.is_cql:
            tau = self.algo_cfg.tau
            params["target"] = jax.tree.map(lambda t, c: (1 - tau) * t + tau * c,
                                            params["target"], params["critic"])
        return params, opt_state, metrics

    def per_transition(self, data: Transitions, hyper: dict) -> dict[str, jax.Array]:
        """What CQL reads per transition beside the recording, once over the whole dataset under
        `hyper`'s reward weights: r_t, and with `algo.calibrated` Cal-QL's V^μ (the discounted
        return-to-go); [N] each, {} for SFT."""
        if not self.is_cql:
            return {}
        reward = rewards(with_reward_weights(self.env, hyper), data)
        if not self.algo_cfg.calibrated:
            return {"reward": reward}
        return {"reward": reward,
                "reference": returns_to_go(reward, data.final, self.algo_cfg.gamma)}

    def updates(self, params: dict, opt_state, data: Transitions, hyper: dict,
                key: jax.Array, count: int):
        """`count` gradient steps on minibatches drawn from `data`; params, opt_state and the
        metrics of each step [count]."""
        derived = self.per_transition(data, hyper)

        def step(carry, k):
            params, opt_state = carry
            k_batch, k_loss = jax.random.split(k)
            batch, batch_derived = sample((data, derived), k_batch, self.algo_cfg.batch_size)
            params, opt_state, metrics = self._update(params, opt_state, batch, hyper, k_loss,
                                                      batch_derived)
            return (params, opt_state), metrics

        (params, opt_state), metrics = jax.lax.scan(step, (params, opt_state),
                                                    jax.random.split(key, count))
        return params, opt_state, metrics

    def iteration(self, runner: RunnerState, data: Transitions
                  ) -> tuple[RunnerState, dict[str, jax.Array]]:
        """`updates_per_iteration` gradient steps on minibatches drawn from `data`, then one
        episode of every env from fresh resets acting with the policy's mode."""
        key, k_updates, k_reset, k_eval = jax.random.split(runner.key, 4)
        params = runner.params
        if "obs_norm" in params:  # the dataset's state statistics, taken in once
            stats = params["obs_norm"]
            params = {**params, "obs_norm": jax.lax.cond(
                stats["count"] > 0, lambda: stats, lambda: normalize.running_stats_update(
                    stats, state_policy.state_features(data.obs)))}
        with jax.named_scope("updates"):
            params, opt_state, metrics = self.updates(params, runner.opt_state, data,
                                                      runner.hyper, k_updates,
                                                      self.algo_cfg.updates_per_iteration)
        with jax.named_scope("evaluation"):
            env = with_reward_weights(self.env, runner.hyper)
            state = rollout.start(env, jax.random.split(k_reset, self.cfg.num_envs))
            _, traj, _ = rollout.run(env, rollout.mean_action(self.apply), params, state,
                                     k_eval, env.config.episode_steps)
        metrics = {**jax.tree.map(jnp.mean, metrics),
                   **rollout_metrics(traj.metrics, traj.done, traj.obs["instruction"],
                                     env.task.instructions), "warmup": 0.0}
        runner = runner.replace(params=params, opt_state=opt_state, key=key,
                                iteration=runner.iteration + 1)
        return runner, metrics

