"""Scripted expert that executes a concept's manipulation blueprint: go to the nearest grasp of
G_set (pre-grasp first, along the grasp's approach axis), close the fingers, then move along
v*_t recomputed from the current P_k^t every step. The demonstration source for SFT."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp

from sage_jax.concepts import transforms as tf
from sage_jax.concepts.blueprints import interaction_direction
from sage_jax.guidance.rewards import pose_distance
from sage_jax.sim.env import ArticulationEnv, State


@dataclasses.dataclass(frozen=True)
class ScriptedExpert:
    """Phase timing in control steps; `pull_speed` in m per control step along v*."""

    env: ArticulationEnv
    approach_steps: int = 20
    insert_steps: int = 12
    close_steps: int = 6
    pregrasp_distance: float = 0.07
    pull_speed: float = 0.02
    hold_gain: float = 0.5

    def act(self, state: State) -> jax.Array:
        """The 7-D action for one env state; [7]."""
        env, info, data = self.env, state.info, state.data
        tcp_pos, tcp_quat = env.tcp_pose(data)
        grasps = env.grasp_set(data, info)
        dist = jax.vmap(lambda p, q: pose_distance(tcp_pos, tcp_quat, p, q))(grasps.pos,
                                                                              grasps.quat)
        k = jnp.argmin(dist)
        g_pos, g_quat = grasps.pos[k], grasps.quat[k]
        approach = tf.quat_to_mat(g_quat)[:, 0]
        t = info.step
        v_star = interaction_direction(info.p_s, g_pos, env.task.goal_sign)
        pulling = t >= self.approach_steps + self.insert_steps + self.close_steps
        target = jnp.where(
            t < self.approach_steps, g_pos - self.pregrasp_distance * approach,
            jnp.where(pulling, tcp_pos + self.pull_speed * v_star
                      + self.hold_gain * (g_pos - tcp_pos), g_pos))
        closed = t >= self.approach_steps + self.insert_steps
        rot = tf.quat_to_axis_angle(tf.quat_mul(g_quat, tf.quat_conj(tcp_quat)))
        cfg = env.config
        return jnp.concatenate([
            jnp.clip((target - tcp_pos) / cfg.max_delta_pos, -1.0, 1.0),
            jnp.clip(rot / cfg.max_delta_rot, -1.0, 1.0),
            jnp.where(closed, 1.0, -1.0)[None],
        ])


BatchPolicy = Callable[[State, jax.Array], jax.Array]


def episode_rollout(env: ArticulationEnv, policy: BatchPolicy, num_steps: int | None = None):
    """A jitted `rollout(keys) -> (final state, per-step metrics [T, B])` of `policy`
    (batched state [B], key -> actions [B, 7]) from fresh resets, one scan. Build it once and
    call it as often as needed: each call of a new one compiles."""
    num_steps = num_steps or env.config.episode_steps

    def body(carry, _):
        state, key = carry
        key, sub = jax.random.split(key)
        nxt = jax.vmap(env.step)(state, policy(state, sub))
        return (nxt, key), nxt.metrics

    @jax.jit
    def rollout(keys):
        state = jax.vmap(env.reset)(keys)
        (state, _), metrics = jax.lax.scan(body, (state, keys[0]), None, length=num_steps)
        return state, metrics

    return rollout


def expert_policy(expert: ScriptedExpert) -> BatchPolicy:
    """The scripted expert as a batched policy (it ignores the key)."""
    return lambda state, key: jax.vmap(expert.act)(state)


def random_policy(env: ArticulationEnv) -> BatchPolicy:
    """Uniform random actions in [-1, 1]."""
    return lambda state, key: jax.random.uniform(key, (state.reward.shape[0], env.action_size),
                                                 minval=-1, maxval=1)


def run_expert(env: ArticulationEnv, keys: jax.Array, num_steps: int | None = None,
               expert: ScriptedExpert | None = None) -> tuple[State, dict[str, jax.Array]]:
    """Roll the expert out on B envs (one per key) for one episode; returns the final state and
    per-step metrics [T, B]."""
    policy = expert_policy(expert or ScriptedExpert(env))
    return episode_rollout(env, policy, num_steps)(keys)


def expert_success_rate(env: ArticulationEnv, keys: jax.Array) -> jax.Array:
    """Fraction of B random instances the expert solves within one episode; []."""
    _, metrics = run_expert(env, keys, env.config.episode_steps)
    # The last step's latched flag is the episode's success (the env resets right after).
    return jnp.mean(metrics["episode_success"][-1])
