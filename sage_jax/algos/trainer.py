"""`Trainer(cfg)`: one jitted training iteration (rollout → advantages → minibatch epochs) for
PPO or GRPO on one task, with the SAGE switches, after an optional SFT warm-up (one jitted
iteration too). Python only runs the outer loop (loop.py)."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import optax

from sage_jax import tasks
from sage_jax.algos import distributed, grpo, ppo, rollout, sft
from sage_jax.algos.config import PPOConfig, TrainConfig, hyper_of
from sage_jax.algos.demos import scripted_expert
from sage_jax.algos.gae import gae
from sage_jax.expert import alignment, tracker
from sage_jax.expert.concept_expert import ConceptExpert
from sage_jax.expert.fit import FitConfig
from sage_jax.expert.guide import ExpertGuide
from sage_jax.guidance.losses import align_loss, align_weight
from sage_jax.observation import PK_FRACTION
from sage_jax.policy import state_policy
from sage_jax.policy.vla import VLA
from sage_jax.sim.env import State
from sage_jax.types import PyTreeNode

# The observation key under which an RL batch carries L_align's teacher features [N, P, D_t].
TEACHER = "align_teacher"


class RunnerState(PyTreeNode):
    """The whole training state carried from one iteration to the next; `hyper` holds the
    value of every sweepable key ({"reward.sigma": [], ...}: config.SWEEP_KEYS), read as data
    so that one compiled iteration serves every member of a sweep; `reference` is GRPO's frozen
    reference policy (with `algo.kl_beta` > 0: the policy RL started from), else None."""

    params: dict
    opt_state: tuple
    env_state: object
    key: jax.Array
    iteration: jax.Array
    hyper: dict
    reference: dict | None = None


class Trainer:
    """Builds the env, policy and optimiser for a TrainConfig; `iteration` is pure and jitted.
    With a `mesh`, the envs are split over its `data` axis (algos/distributed.py)."""

    inputs: tuple = ()  # the iteration's arguments beside the runner: none (it collects its own)

    def __init__(self, cfg: TrainConfig, mesh=None):
        self.cfg = cfg
        self.mesh = mesh
        if mesh is not None:
            distributed.check_batch(cfg.num_envs, mesh, getattr(cfg.algo, "group_size", None))
        self.algo_cfg = a = cfg.algo
        self.is_ppo = isinstance(a, PPOConfig)
        env = tasks.make(cfg.task, reward=cfg.sage.reward, tracking=bool(cfg.sage.expert),
                         **dataclasses.asdict(cfg.env))
        # Potential shaping discounts Φ(s') by the algorithm's γ (GRPO's return: undiscounted).
        self.env = env.with_reward(dataclasses.replace(env.reward,
                                                       gamma=a.gamma if self.is_ppo else 1.0))
        self.rollout_steps = a.rollout_steps if self.is_ppo else self.env.config.episode_steps
        self.steps_per_iteration = cfg.num_envs * self.rollout_steps
        self.sft_iterations = cfg.sft.iterations if cfg.warmup == "sft" else 0
        self.sft_steps_per_iteration = cfg.num_envs * self.env.config.episode_steps
        self.sft_expert_envs = round(cfg.sft.expert_envs * cfg.num_envs)
        rl_steps = cfg.total_steps - self.sft_iterations * self.sft_steps_per_iteration
        self.num_iterations = max(0, rl_steps) // self.steps_per_iteration
        if self.sft_iterations + self.num_iterations == 0:
            raise ValueError(f"total_steps ({cfg.total_steps}) is less than one iteration "
                             f"({self.steps_per_iteration} env steps)")
        self.hyper = hyper_of(cfg)
        updates = max(1, self.num_iterations * a.epochs * a.minibatches)
        self.optimizer = adam(a.learning_rate, a.max_grad_norm, updates if a.anneal_lr else None)
        # Same optimiser structure, so one RunnerState fits both phases.
        self.sft_optimizer = adam(cfg.sft.learning_rate, cfg.sft.max_grad_norm)
        self.expert = scripted_expert(self.env)
        sizes = self.env.observation_size
        self.obs_dim = obs_dim = sum(sizes[k][0] for k in state_policy.STATE_KEYS)
        if cfg.policy.kind == "vla":
            self.vla = VLA(cfg.vla, self.env.task.instructions, sizes, self.env.action_size)
            self._init_params = self._vla_init
        else:
            self._init_params = lambda k: state_policy.init(k, obs_dim, self.env.action_size,
                                                            cfg.policy)
        self.rl_apply = _with_min_std(self.apply, self.algo_cfg.min_std)
        self.align = cfg.sage.align
        self.concept_expert = (ConceptExpert(cfg.sage.expert, self.env.blueprint.name,
                                             cfg.sage.guidance, cfg.tracker,
                                             FitConfig(steps=cfg.sage.fit_steps),
                                             cfg.sage.path)
                               if cfg.sage.expert else None)
        # Fitted under every sage.params (gt_all's guide ignores it), so that a sweep's arms
        # share one program.
        fits_per_step = (max(1, int(cfg.sage.fit_share * cfg.num_envs))
                         if cfg.sage.fit_steps else 0)
        if (self.concept_expert and self.concept_expert.held_out
                and self.concept_expert.path == "concept" and fits_per_step
                and fits_per_step < cfg.num_envs):
            raise ValueError(
                f"sage.fit_share={cfg.sage.fit_share}: the task's concept is held out of the "
                "expert's pre-training, so an episode left unfitted would be guided by an "
                "untrained estimate; set sage.fit_share=1 (every starting episode fitted) or "
                "guide by its class (sage.path=class)")
        # The teacher L_align aligns to: the expert's encoder, else random features.
        self.teacher_dim = (self.concept_expert.token_dim if self.concept_expert
                            else cfg.vla.dim)
        if self.align and not self.concept_expert:
            self.teacher = alignment.teacher_init(3 * cfg.vla.patch ** 2, cfg.vla.dim)
        features = lambda params, obs: jax.vmap(self.vla.features, in_axes=(None, 0))(
            params, obs)[0]
        self.guide = (ExpertGuide(self.concept_expert, self.env.blueprint, features,
                                  fits_per_step) if self.concept_expert else None)

    def _vla_init(self, key: jax.Array) -> dict:
        """VLA parameters, the state statistics, the Adapter (with sage.align or the concept
        expert) and the dynamic head (with the concept expert)."""
        k_vla, k_adapter, k_tracker = jax.random.split(key, 3)
        params = state_policy.with_obs_norm(self.vla.init(k_vla), self.obs_dim, self.cfg.policy)
        if self.align or self.concept_expert:
            params["adapter"] = alignment.adapter_init(k_adapter, self.cfg.vla.dim,
                                                       self.teacher_dim)
        if self.concept_expert:
            params["tracker"] = self.concept_expert.init_tracker(k_tracker, self.teacher_dim)
        return params

    def _forward(self, params: dict, obs: dict[str, jax.Array]):
        """The policy on a batch of observations [N, ...], once: (distribution [N, A], value
        [N], F_VLA [N, T, D] for the VLA, else None), for the losses that share it."""
        if self.cfg.policy.kind != "vla":
            return *state_policy.apply(params, obs), None
        return jax.vmap(self.vla.apply, in_axes=(None, 0))(params, obs)

    def apply(self, params: dict, obs: dict[str, jax.Array]):
        """The policy on a batch of observations [N, ...]: (distribution [N, A], value [N])."""
        return self._forward(params, obs)[:2]

    def init(self, key: jax.Array, hyper: dict | None = None) -> RunnerState:
        """Fresh parameters, optimiser state and envs; `hyper` (default: the config's) sets
        the sweepable keys ({key: []})."""
        hyper = {k: jnp.asarray(v, jnp.float32) for k, v in (hyper or self.hyper).items()}
        k_params, k_env, key = jax.random.split(key, 3)
        params = self._init_params(k_params)
        env_state = self._reset(self.env_for(hyper), self._reset_keys(k_env), params, hyper)
        opt_state = (self.sft_optimizer.init(params) if self.sft_iterations
                     else self._rl_opt_state(params, hyper))
        return RunnerState(params=params, opt_state=opt_state, env_state=env_state, key=key,
                           iteration=jnp.zeros((), jnp.int32), hyper=hyper,
                           reference=params if self.uses_reference else None)

    def env_for(self, hyper: dict):
        """The env with the reward weights of `hyper` (traced values inside a jit)."""
        return with_reward_weights(self.env, hyper)

    def _rl_opt_state(self, params: dict, hyper: dict) -> tuple:
        """A fresh RL optimiser state whose learning rate is `hyper`'s."""
        return with_learning_rate(self.optimizer.init(params), hyper["algo.learning_rate"])

    def _algo(self, hyper: dict):
        """The algorithm's config with `hyper`'s clip range and entropy coefficient."""
        return dataclasses.replace(self.algo_cfg, clip_eps=hyper["algo.clip_eps"],
                                   entropy_coef=hyper["algo.entropy_coef"])

    def _lambda_kcs(self, hyper: dict) -> jax.Array | float:
        """λ_k of L_kcs (0 with sage.kcs off)."""
        return hyper["sage.lambda_kcs"] if self.cfg.sage.kcs else 0.0

    def _target_kl(self, hyper: dict) -> jax.Array | None:
        """The KL limit of an RL iteration's steps: `hyper`'s where the config sets one or a
        sweep varies it, else None (the steps compiled without the limit's bookkeeping)."""
        swept = any(key == "algo.target_kl" for key, _ in self.cfg.sweep.values)
        return hyper["algo.target_kl"] if swept or self.algo_cfg.target_kl is not None else None

    @property
    def uses_reference(self) -> bool:
        """Whether the RL loss has a KL to a reference policy (GRPO with kl_beta > 0)."""
        return not self.is_ppo and self.cfg.algo.kl_beta > 0

    @property
    def warmup_gamma(self) -> float:
        """The discount of the warm-up's return-to-go, the value target PPO's critic fits there
        (GRPO has no critic: the default γ, weighted 0)."""
        return self.algo_cfg.gamma if self.is_ppo else PPOConfig().gamma

    def _reset(self, env, keys: jax.Array, params: dict, hyper: dict):
        """Fresh envs [B], one per key, guided (by the concept expert with `params`' dynamic
        head, `hyper`'s sage.params) and split over the mesh's devices when there is one."""
        state = distributed.constrain_envs(jax.vmap(env.reset)(keys), self.mesh)
        return rollout.guided(self.guide_for(hyper), params, state)

    def guide_for(self, hyper: dict) -> rollout.GuideFn | None:
        """The concept expert's guide under `hyper`'s sage.params, read as data so that a
        sweep's arms that differ in what guides share one program; None without an expert."""
        if self.guide is None:
            return None
        return functools.partial(self.guide, mode=hyper["sage.params"].astype(jnp.int32))

    def _reset_keys(self, key: jax.Array) -> jax.Array:
        if not self.is_ppo:
            return grpo.group_keys(key, self.cfg.num_envs, self.algo_cfg.group_size)
        return jax.random.split(key, self.cfg.num_envs)

    def iteration(self, runner: RunnerState) -> tuple[RunnerState, dict[str, jax.Array]]:
        """One iteration: rollout, advantages, `epochs` × `minibatches` gradient steps."""
        key, k_roll, k_reset, k_update = jax.random.split(runner.key, 4)
        env_state, traj, last = self.collect(runner, k_roll, k_reset)
        batch = self.batch_of(traj, last["value"])
        params, opt_state, loss_metrics = self.update(runner, batch, traj.obs, k_update)
        metrics = {**loss_metrics, "warmup": 0.0,
                   **rollout_metrics(traj.metrics, traj.done, traj.obs["instruction"],
                                     self.env.task.instructions)}
        if self.is_ppo:
            metrics["explained_variance"] = ppo.explained_variance(batch.value, batch.target)
        else:
            trajectory_advantage = batch.advantage.reshape(traj.reward.shape)[0]  # A_i [B]
            metrics |= grpo.all_fail_diagnostics(traj.metrics["episode_success"][-1],
                                                 trajectory_advantage, self.algo_cfg.group_size)
            for name, values in (("advantage", trajectory_advantage),
                                 ("advantage_scale", jnp.abs(trajectory_advantage))):
                metrics |= mean_by_part(name, values, jnp.ones_like(values),
                                        traj.obs["instruction"][0], self.env.task.instructions)
        runner = runner.replace(params=params, opt_state=opt_state, env_state=env_state,
                                key=key, iteration=runner.iteration + 1)
        return runner, metrics

    def collect(self, runner: RunnerState, k_roll: jax.Array, k_reset: jax.Array
                ) -> tuple[State, rollout.Step, dict[str, jax.Array]]:
        """The iteration's rollout (GRPO's groups restarted first): the envs after it [B], the
        steps [T, B, ...] and the policy's decision on the last state."""
        env, env_state = self.env_for(runner.hyper), runner.env_state
        if not self.is_ppo:
            # Every group restarts together on one fresh object: returns are comparable.
            env_state = self._reset(env, self._reset_keys(k_reset), runner.params,
                                    runner.hyper)
        with jax.named_scope("rollout"):
            return rollout.run(env, rollout.sampling(self.rl_apply), runner.params, env_state,
                               k_roll, self.rollout_steps, self.guide_for(runner.hyper),
                               kcs_until_goal=self.cfg.sage.kcs_until_goal)

    def batch_of(self, traj: rollout.Step, last_value: jax.Array) -> ppo.Batch:
        """The update's samples [T·B, ...] of a rollout: advantages, targets and, with L_align,
        the frozen teacher's features (once per sample rather than once per epoch)."""
        with jax.named_scope("advantages"):
            advantage, target = self._advantages(traj, last_value)
        obs = traj.obs
        if self.align:
            with jax.named_scope("teacher"):
                obs = {**obs, TEACHER: jax.lax.map(self._teacher_features, obs["depth"])}
        batch = ppo.Batch(obs=obs, action=traj.decision["action"],
                          log_prob=traj.decision["log_prob"], advantage=advantage,
                          target=target, value=traj.decision["value"], v_star=traj.v_star,
                          kcs_mask=traj.kcs_mask)
        return jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), batch)

    def update(self, runner: RunnerState, batch: ppo.Batch, obs: dict[str, jax.Array],
               key: jax.Array) -> tuple[dict, tuple, dict[str, jax.Array]]:
        """The iteration's `epochs` × `minibatches` gradient steps on `batch`, after the state
        statistics take in the rollout's observations `obs` [T, B, ...] (as brax does):
        parameters, optimiser state, loss metrics."""
        with jax.named_scope("update"):
            params = (state_policy.update_obs_norm(runner.params, obs)
                      if self.algo_cfg.obs_norm_in_rl else runner.params)
            lambda_align = self.align_weight(runner.iteration, runner.hyper)
            loss = lambda p, b: self._loss(p, b, runner.hyper, lambda_align, runner.reference)
            return minibatch_epochs(loss, self.optimizer, params, runner.opt_state, batch, key,
                                    self.algo_cfg.epochs, self.algo_cfg.minibatches,
                                    self._target_kl(runner.hyper))

    def _advantages(self, traj: rollout.Step, last_value: jax.Array):
        """Advantages and value targets [T, B]: GAE for PPO, group-standardised returns for
        GRPO (no critic: targets 0)."""
        c = self.algo_cfg
        if self.is_ppo:
            return gae(traj.reward, traj.decision["value"], traj.done, traj.truncated,
                       last_value, c.gamma, c.gae_lambda)
        if c.advantage in ("split", "split_group"):
            adv = grpo.split_advantages(jnp.sum(traj.metrics["reward_success"], axis=0),
                                        jnp.sum(traj.metrics["reward_dense"], axis=0),
                                        c.group_size, c.eps, c.advantage == "split_group")
        else:
            returns = jnp.sum(traj.reward, axis=0)  # R_i of each trajectory [B]
            adv = grpo.group_advantages(returns, c.group_size, c.eps)
        parts = len(self.env.task.instructions)
        if c.balance_parts and parts > 1:
            adv = grpo.balance_parts(adv, traj.obs["instruction"][0], parts, c.eps)
        adv = jnp.broadcast_to(adv, traj.reward.shape)
        return adv, jnp.zeros_like(adv)

    def _loss(self, params, batch, hyper: dict, lambda_align: jax.Array,
              reference: dict | None = None):
        """The RL loss (+ λ_a(t)·L_align, + the dynamic head's supervision) on a minibatch
        [N], from one forward pass of the policy; [] and metrics."""
        dist, value, f_vla = self._forward(params, batch.obs)
        dist = dist.with_min_std(self.algo_cfg.min_std)
        algo, lambda_kcs = self._algo(hyper), self._lambda_kcs(hyper)
        if self.is_ppo:
            loss, metrics = ppo.ppo_objective(dist, value, batch, algo, lambda_kcs)
        else:
            ref_dist = grpo.reference_dist(self.rl_apply, reference, batch.obs, algo)
            loss, metrics = grpo.grpo_objective(dist, ref_dist, batch, algo, lambda_kcs)
        if self.align:
            l_align = self._align_loss(params, f_vla, batch.obs)
            loss = loss + lambda_align * l_align
            metrics = {**metrics, "loss": loss, "loss_align": l_align,
                       "lambda_align": lambda_align}
        return self._with_tracking(params, f_vla, batch.obs, loss, metrics)

    def _with_tracking(self, params: dict, f_vla: jax.Array | None, obs: dict[str, jax.Array],
                       loss: jax.Array, metrics: dict[str, jax.Array]
                       ) -> tuple[jax.Array, dict[str, jax.Array]]:
        """The loss plus the dynamic head's supervision by the simulator's P_k^t (training only)
        with the concept expert, from F_VLA [N, T, D]; as it is without."""
        if not self.concept_expert:
            return loss, metrics
        fit, abs_err = tracker.tracking_loss(self.guide.track_logits(params, f_vla, obs),
                                             obs["privileged"][:, PK_FRACTION])
        loss = loss + self.cfg.tracker.weight * fit
        return loss, {**metrics, "loss": loss, "loss_track": fit, "tracking_error_fit": abs_err}

    def _teacher_features(self, depth: jax.Array) -> jax.Array:
        """The frozen teacher's features of each observation's patch point maps (the concept
        expert's encoder, else random features), from the depth; [N, H, W] -> [N, P, D_t]."""
        camera = self.env.camera
        maps = jax.vmap(lambda d: alignment.patch_point_maps(camera, d,
                                                             self.cfg.vla.patch))(depth)
        if self.concept_expert:
            return jax.vmap(lambda m: self.concept_expert.teacher_features(camera, m))(maps)
        return alignment.teacher_features(self.teacher, maps)

    def _align_loss(self, params: dict, f_vla: jax.Array, obs: dict[str, jax.Array]
                    ) -> jax.Array:
        """L_align between Adapter(F_VLA [N, T, D]) of the patch tokens and the frozen
        teacher's features of the same patches (`obs[TEACHER]`, [N, P, D_t]); []."""
        patches = f_vla[:, : self.vla.num_patches]
        adapted = jax.vmap(lambda f: alignment.adapter(params["adapter"], f))(patches)
        teacher = obs[TEACHER]
        return align_loss(adapted.reshape(-1, adapted.shape[-1]),
                          teacher.reshape(-1, teacher.shape[-1]))

    def align_weight(self, iteration: jax.Array, hyper: dict | None = None) -> jax.Array:
        """λ_a(t) at a (global) iteration, t counted from the start of RL, with `hyper`'s λ_a0
        and horizon (default: the config's); []."""
        hyper = hyper or self.hyper
        if not self.align:
            return jnp.zeros((), jnp.float32)
        horizon = jnp.maximum(1.0, hyper["sage.align_horizon"] * self.num_iterations)
        return align_weight(iteration - self.sft_iterations, hyper["sage.lambda_align"],
                            horizon)

    @property
    def total_iterations(self) -> int:
        """SFT warm-up iterations followed by RL iterations."""
        return self.sft_iterations + self.num_iterations

    def env_steps(self, iterations: int) -> int:
        """Env steps taken by the first `iterations` iterations (warm-up included)."""
        warm = min(iterations, self.sft_iterations)
        return (warm * self.sft_steps_per_iteration
                + (iterations - warm) * self.steps_per_iteration)

    def sft_iteration(self, runner: RunnerState) -> tuple[RunnerState, dict[str, jax.Array]]:
        """One warm-up iteration: one episode per env of the β-mixture of expert and student
        (the expert alone in the first `sft_expert_envs` envs) from fresh resets, labelled by
        the expert, then `epochs` × `minibatches` SFT steps. The rollout metrics are the
        mixture's envs' only."""
        c = self.cfg.sft
        key, k_reset, k_roll, k_update = jax.random.split(runner.key, 4)
        env = self.env_for(runner.hyper)
        env_state = self._reset(env, jax.random.split(k_reset, self.cfg.num_envs),
                                runner.params, runner.hyper)
        beta = sft.expert_share(runner.iteration, c)
        with jax.named_scope("demonstrations"):
            env_state, demo = sft.collect(env, self.expert, self.apply, runner.params,
                                          env_state, k_roll, self.env.config.episode_steps,
                                          beta, c.expert_noise, self.warmup_gamma,
                                          self.guide_for(runner.hyper),
                                          c.student_action == "mean", self.sft_expert_envs,
                                          self.cfg.sage.kcs_until_goal)
        value_coef = self.algo_cfg.value_coef if self.is_ppo else 0.0

        def loss(p, b):
            dist, value, f_vla = self._forward(p, b.obs)
            return self._with_tracking(p, f_vla, b.obs, *sft.sft_objective(
                dist, value, b, value_coef, self._lambda_kcs(runner.hyper)))
        flat = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), demo)
        with jax.named_scope("update"):
            params = state_policy.update_obs_norm(runner.params, demo.obs)
            params, opt_state, loss_metrics = minibatch_epochs(
                loss, self.sft_optimizer, params, runner.opt_state, flat, k_update,
                c.epochs, c.minibatches)
        mixed = slice(self.sft_expert_envs, None)
        metrics = {**loss_metrics,
                   **rollout_metrics(jax.tree.map(lambda x: x[:, mixed], demo.metrics),
                                     demo.done[:, mixed], demo.obs["instruction"][:, mixed],
                                     self.env.task.instructions),
                   "sft_beta": beta, "warmup": 1.0}
        runner = runner.replace(params=params, opt_state=opt_state, env_state=env_state,
                                key=key, iteration=runner.iteration + 1)
        return runner, metrics

    def start_rl(self, runner: RunnerState) -> RunnerState:
        """Hand over from the warm-up to RL: a fresh RL optimiser state, same parameters, which
        become the reference policy where the loss has one."""
        return runner.replace(opt_state=self._rl_opt_state(runner.params, runner.hyper),
                              reference=runner.params if self.uses_reference else None)


def with_reward_weights(env, hyper: dict):
    """`env` with the reward weights of `hyper` ({"reward.sigma": [], ...}; traced values
    inside a jit)."""
    names = [k.split(".", 1)[1] for k in hyper if k.startswith("reward.")]
    config = dataclasses.replace(env.reward.config, **{n: hyper[f"reward.{n}"] for n in names})
    return env.with_reward(dataclasses.replace(env.reward, config=config))


def _with_min_std(apply, min_std: float):
    """`apply` with its distribution's std floored at `min_std` (RL's exploration floor)."""
    def floored(params: dict, obs: dict[str, jax.Array]):
        dist, value = apply(params, obs)
        return dist.with_min_std(min_std), value

    return floored


def adam(learning_rate: float, max_grad_norm: float, anneal_updates: int | None = None
          ) -> optax.GradientTransformation:
    """Adam after global-norm clipping, its learning rate an injectable hyper-parameter (kept in
    the optimiser state, so each member of a sweep has its own), annealed linearly to 0 over
    `anneal_updates` updates when given."""
    anneal = (optax.linear_schedule(1.0, 0.0, anneal_updates) if anneal_updates
              else optax.constant_schedule(1.0))
    return optax.chain(optax.clip_by_global_norm(max_grad_norm),
                       optax.inject_hyperparams(optax.adam)(learning_rate=learning_rate,
                                                            eps=1e-5),
                       optax.scale_by_schedule(anneal))


def with_learning_rate(opt_state: tuple, learning_rate: jax.Array) -> tuple:
    """An `adam` state with its learning rate set."""
    clip, adam, anneal = opt_state
    hyperparams = {**adam.hyperparams, "learning_rate": jnp.asarray(learning_rate, jnp.float32)}
    return clip, adam._replace(hyperparams=hyperparams), anneal


def minibatch_epochs(loss_fn, optimizer: optax.GradientTransformation, params: dict,
                     opt_state, batch, key: jax.Array, epochs: int, minibatches: int,
                     target_kl: float | None = None):
    """`epochs` passes of `minibatches` gradient steps of `loss_fn(params, minibatch) ->
    (loss, metrics)` over a shuffled flat batch [N, ...]; params, opt_state, mean metrics.
    With `target_kl` (a float, traced or not; inf: no limit), the iteration's steps stop at the
    first minibatch whose approximate KL to the rollout policy (metrics["approx_kl"]) exceeds
    it, that one not applied; the fraction of steps taken is logged as "update_fraction"."""
    n = jax.tree.leaves(batch)[0].shape[0]
    size = n // minibatches
    grad_fn = jax.value_and_grad(loss_fn, has_aux=True)

    def minibatch_step(carry, indices):
        params, opt_state, stopped = carry
        (_, metrics), grads = grad_fn(params, jax.tree.map(lambda x: x[indices], batch))
        updates, new_opt_state = optimizer.update(grads, opt_state, params)
        new_params = optax.apply_updates(params, updates)
        if target_kl is not None:
            stopped = stopped | (metrics["approx_kl"] > target_kl)
            keep = lambda old, new: jax.tree.map(lambda o, u: jnp.where(stopped, o, u), old, new)
            new_params, new_opt_state = keep(params, new_params), keep(opt_state, new_opt_state)
            metrics = {**metrics, "update_fraction": 1.0 - stopped.astype(jnp.float32)}
        return (new_params, new_opt_state, stopped), metrics

    def epoch(carry, k):
        # Each step gathers its own minibatch: no shuffled copy of the whole batch.
        indices = jax.random.permutation(k, n)[: size * minibatches].reshape(minibatches, size)
        return jax.lax.scan(minibatch_step, carry, indices)

    (params, opt_state, _), metrics = jax.lax.scan(
        epoch, (params, opt_state, jnp.asarray(False)), jax.random.split(key, epochs))
    return params, opt_state, jax.tree.map(jnp.mean, metrics)


def rollout_metrics(metrics: dict[str, jax.Array], done: jax.Array, instruction: jax.Array,
                    instructions: tuple[str, ...]) -> dict[str, jax.Array]:
    """Mean of every reward term per step [T, B], and success over the episodes that
    finished (`instruction` [T, B]: each step's target part, an index into `instructions`).
    On a task with several target parts each part's success is logged too, and `success` is
    their mean: a stratified estimate of the same rate that the share of episodes each part
    drew in this rollout does not move (GRPO's groups share one part, so that share varies
    by several points from one iteration to the next)."""
    out = {f"reward/{k}": jnp.mean(v) for k, v in metrics.items()}
    done = done.astype(jnp.float32)
    out["episodes"] = jnp.sum(done)
    parts = mean_by_part("success", metrics["episode_success"], done, instruction, instructions)
    out["success"] = (jnp.nanmean(jnp.stack(list(parts.values()))) if parts
                      else mean_or_nan(metrics["episode_success"], done))
    return out | parts


def mean_or_nan(values: jax.Array, mask: jax.Array) -> jax.Array:
    """`ppo.masked_mean` of `values` where `mask` is 1.0 (one shape, e.g. [T, B]), but NaN
    where the mask is empty: a metric with nothing to average is missing, not 0."""
    return jnp.where(jnp.sum(mask) > 0, ppo.masked_mean(values, mask), jnp.nan)


def part_key(metric: str, instruction: str) -> str:
    """The name of one target part's metric: "<metric>/<its instruction's words joined by _>"."""
    return metric + "/" + "_".join(instruction.split())


def part_success_key(instruction: str) -> str:
    """The metric name of one target part's success."""
    return part_key("success", instruction)


def mean_by_part(metric: str, values: jax.Array, mask: jax.Array, instruction: jax.Array,
                 instructions: tuple[str, ...]) -> dict[str, jax.Array]:
    """`values` averaged where `mask` is 1.0 (e.g. the steps that finish an episode) over each
    instruction's (each target part's) entries, all of one shape, under `part_key(metric,
    ...)` (NaN where it has none); {} for a task with one instruction. With GRPO's trajectory
    advantage, a part's mean is near 0 unless the centring leaves its returns below
    another's."""
    if len(instructions) < 2:
        return {}
    mask = mask.astype(jnp.float32)
    return {part_key(metric, text): mean_or_nan(values, mask * (instruction == i))
            for i, text in enumerate(instructions)}
