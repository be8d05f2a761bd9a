"""The project's tasks as brax environments (`pip install -e ".[brax]"`), for brax's own
trainers (`brax.training.agents.ppo.train`, `sac.train`):

    from brax.training.agents.ppo import train as ppo
    from sage_jax.interop import brax as sage_brax

    env = sage_brax.TaskEnv.make("drawer")                     # brax's wrappers (wrap_env=True)
    ppo.train(env, num_timesteps=..., episode_length=env.episode_length, ...)

    batched = sage_brax.BatchedTaskEnv.make("drawer")          # our autoreset (wrap_env=False)
    ppo.train(batched, wrap_env=False, episode_length=batched.episode_length, ...)
    sac.train(batched, wrap_env_fn=sage_brax.keep_batched, episode_length=..., ...)

Two ways, because brax's AutoResetWrapper restarts every env from its *first* state: with its
wrappers each env sees one object for the whole run. `BatchedTaskEnv` keeps the project's
autoreset (a fresh object, pose and start state every episode) and keeps the episode
bookkeeping brax's EpisodeWrapper would (`steps`, `truncation`, `episode_done`,
`episode_metrics`). Observations: the 25-D state (`policy.state_policy.state_features`) as an
array; with the camera a dict `{"state", "pixels/depth", "pixels/seg"}` (brax's vision
networks read `pixels/` keys). Metrics: every reward term of the step, `episode_success`
(latched) and `final_success` (the latched success on an episode's last step, so its
per-episode sum — brax's `eval/episode_final_success` — is the success rate).
brax 0.14.2's SAC fails on `wrap_env=False` (an unbound `rng`); `wrap_env_fn=keep_batched`
takes the wrapping path with the batched env left as it is, for PPO and SAC alike.

The envs step MJX's JAX engine (`impl=jax`, whatever the device): brax's trainers shard the
step over a device mesh, which the C engine's host callback cannot join.

brax is never imported by the rest of the package. brax 0.14 still calls
`jax.device_put_replicated`, which jax 0.10 removed; `install_jax_compat()` (run on import)
puts back an equivalent where it is missing.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs import base as brax_base

from sage_jax import tasks
from sage_jax.policy.state_policy import state_features


def _device_put_replicated(x: Any, devices: list) -> Any:
    """x on every device, stacked on a new leading axis sharded over them (what jax < 0.10's
    `device_put_replicated` gave, as pmap takes it)."""
    mesh = jax.sharding.Mesh(np.asarray(devices), ("devices",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("devices"))
    return jax.tree.map(
        lambda a: jax.device_put(jnp.stack([jnp.asarray(a)] * len(devices)), sharding), x)


def install_jax_compat() -> None:
    """Puts `jax.device_put_replicated` back where this jax lacks it (brax 0.14 calls it)."""
    if not hasattr(jax, "device_put_replicated"):
        jax.device_put_replicated = _device_put_replicated


install_jax_compat()


def brax_observation(env: tasks.ArticulationEnv, obs: dict[str, jax.Array]) -> Any:
    """A project observation as brax's: the state [..., 25], or with the camera
    {"state", "pixels/depth" [..., H, W, 1], "pixels/seg" [..., H, W, 1]}."""
    state = state_features(obs)
    if env.camera is None:
        return state
    return {"state": state, "pixels/depth": obs["depth"][..., None],
            "pixels/seg": obs["seg"][..., None].astype(jnp.float32)}


def _metrics(metrics: dict[str, jax.Array], episode_over: jax.Array) -> dict[str, jax.Array]:
    """The step's metrics with `final_success`: the latched success where the episode ends."""
    return {**metrics, "final_success": metrics["episode_success"] * episode_over}


def keep_batched(env: BatchedTaskEnv, **_: Any) -> BatchedTaskEnv:
    """brax's `wrap_env_fn` that leaves a `BatchedTaskEnv` unwrapped (its episode length,
    action repeat and randomisation arguments are the env's own business)."""
    if not isinstance(env, BatchedTaskEnv):
        raise TypeError(f"keep_batched takes a BatchedTaskEnv, not {type(env).__name__}")
    return env


class TaskEnv(brax_base.Env):
    """One instance of a task as a `brax.envs.Env`, for brax's training wrappers: no reset of
    its own and no time limit (brax's EpisodeWrapper sets it, `episode_length`); `done` is the
    task's termination (success with `terminate_on_success`, or a physics blow-up)."""

    def __init__(self, env: tasks.ArticulationEnv):
        self.env = env

    @classmethod
    def make(cls, task: str, **overrides: Any) -> TaskEnv:
        """The brax env of a registered task (or `urdf:<folder>`); overrides as `tasks.make`,
        on MJX's JAX engine unless `impl` says otherwise (brax's trainers shard the step over
        a device mesh, which the C engine's host callback cannot join)."""
        return cls(tasks.make(task, **{"impl": "jax", **overrides}))

    @property
    def episode_length(self) -> int:
        return self.env.config.episode_steps

    def reset(self, rng: jax.Array) -> brax_base.State:
        state = self.env.reset(rng)
        return brax_base.State(pipeline_state=state,
                               obs=brax_observation(self.env, state.obs),
                               reward=state.reward, done=jnp.zeros((), jnp.float32),
                               metrics=_metrics(state.metrics, jnp.zeros((), jnp.float32)),
                               info={})

    def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
        inner = self.env.conclude(self.env.advance(state.pipeline_state, action))
        ended = inner.done & ~inner.truncated | (inner.metrics["blowup"] > 0)
        return state.replace(pipeline_state=inner, obs=brax_observation(self.env, inner.obs),
                             reward=inner.reward, done=ended.astype(jnp.float32),
                             metrics=_metrics(inner.metrics, inner.done.astype(jnp.float32)))

    @property
    def observation_size(self) -> Any:
        obs = jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs
        return jax.tree.map(lambda x: x.shape[-1] if x.ndim == 1 else x.shape, obs)

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return "mjx"


class BatchedTaskEnv(TaskEnv):
    """A batch of instances for brax's trainers with `wrap_env=False`: `reset(keys [n, 2])`,
    `step(state, actions [n, 7])`, with the project's autoreset (a fresh object every episode)
    and the episode bookkeeping of brax's EpisodeWrapper in `info`."""

    def reset(self, rng: jax.Array) -> brax_base.State:
        state = jax.vmap(super().reset)(rng)
        zeros = jnp.zeros(rng.shape[:-1], jnp.float32)
        episode = {"sum_reward": zeros, "length": zeros,
                   **{k: zeros for k in state.metrics if k != "reward"}}
        return state.replace(info={"steps": zeros, "truncation": zeros, "episode_done": zeros,
                                   "episode_metrics": episode})

    def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
        inner = jax.vmap(self.env.step)(state.pipeline_state, action)
        done = inner.done.astype(jnp.float32)
        info = state.info
        fresh = 1.0 - info["episode_done"]  # sums restart after an episode's last step
        metrics = _metrics(inner.metrics, done)
        step_values = {**metrics, "sum_reward": inner.reward, "length": jnp.ones_like(done)}
        episode = {k: v * fresh + step_values[k] for k, v in info["episode_metrics"].items()}
        steps = info["steps"] * fresh + 1.0
        return state.replace(
            pipeline_state=inner, obs=brax_observation(self.env, inner.obs),
            reward=inner.reward, done=done, metrics=metrics,
            info={"steps": steps, "truncation": inner.truncated.astype(jnp.float32),
                  "episode_done": done, "episode_metrics": episode})

    @property
    def observation_size(self) -> Any:
        return TaskEnv(self.env).observation_size
