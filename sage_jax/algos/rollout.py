"""The rollout engine: T control steps of a batch of envs under a policy as one `lax.scan`,
used by RL, the SFT collection, the rollout recorder and the scripted expert's episodes.

One policy signature: `policy(params, state [B], key) -> decision`, a dict with the actions
[B, 7] under "action" and whatever else the caller keeps per step (log-probability, value,
an expert's label). The scan carries the decision for the state it holds: a step executes it,
and the policy decides on the next state within the same step, so that with a concept expert
XLA computes F_VLA once for the guide and the policy.

With a guide (`guide(params, state [B]) -> state`, the concept expert's), each step runs the
env's pieces itself: `advance` (physics, observation of the post-step state), the guide on
that state, `conclude` (reward and done from that same state and guide) and, when some env is
done, `autoreset` and the guide of the new episodes. Without one, the env's own `step`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from sage_jax.guidance.guide import guided_grasps, kcs_target
from sage_jax.nn.distributions import DiagNormal
from sage_jax.sim.env import ArticulationEnv, State
from sage_jax.sim.staged import StagedEnv
from sage_jax.types import PyTreeNode

# (params, batched observations) -> (action distribution [B, A], value [B])
PolicyApply = Callable[[dict, dict], tuple[DiagNormal, jax.Array]]
# (params, batched state [B], key) -> {"action": [B, 7], ...}
Policy = Callable[[Any, State, jax.Array], dict[str, jax.Array]]
# (params, batched state [B]) -> the state with the concept expert's guide
GuideFn = Callable[[Any, State], State]
# (state acted on [B], action [B, 7], post-step state [B]) -> {name: [B, ...]}
RecordFn = Callable[[State, jax.Array, State], dict[str, jax.Array]]


class Step(PyTreeNode):
    """One control step of B envs (stacked to [T, B, ...] by the scan): the observation acted
    on, the policy's decision there, v* and the L_kcs mask at that state, and what the env
    returned for the action (reward, done, truncated, every reward term); `record` is the
    record function's output ({} without one)."""

    obs: dict[str, jax.Array]
    decision: dict[str, jax.Array]
    v_star: jax.Array
    kcs_mask: jax.Array
    reward: jax.Array
    done: jax.Array
    truncated: jax.Array
    metrics: dict[str, jax.Array]
    record: dict[str, jax.Array]


def sampling(apply: PolicyApply) -> Policy:
    """A trained policy acting with a sample of its Gaussian: action, log_prob, value."""
    def decide(params: dict, state: State, key: jax.Array) -> dict[str, jax.Array]:
        dist, value = apply(params, state.obs)
        action = dist.sample(key)
        return {"action": action, "log_prob": dist.log_prob(action), "value": value}
    return decide


def mean_action(apply: PolicyApply) -> Policy:
    """A trained policy acting with its mean action."""
    return lambda params, state, key: {"action": apply(params, state.obs)[0].mode()}


def scripted(act: Callable[[State, jax.Array], jax.Array]) -> Policy:
    """A policy without parameters ((state [B], key) -> actions [B, 7])."""
    return lambda params, state, key: {"action": act(state, key)}


def guided(guide: GuideFn | None, params: Any, state: State) -> State:
    """The state with the concept expert's guide; as it is without one (the simulator's
    instance guides)."""
    return state if guide is None else guide(params, state)


def kcs_targets(env: ArticulationEnv, state: State, until_goal: bool = False
                ) -> tuple[jax.Array, jax.Array]:
    """v*_t of each env's guide [B, 3] and the L_kcs mask [B]: whether the gripper holds the
    part as the guide sees it, at a grasp of the guide's G_set with the fingers closed (moving
    along the joint is what the task needs there; an estimated guide reads no simulator state
    but the gripper's own), with `until_goal` only until the episode has first reached its goal
    (`kcs_gate`)."""
    def one(s: State) -> tuple[jax.Array, jax.Array]:
        if isinstance(env, StagedEnv):  # the active stage's v* and whether its object is held
            v_star, holding = env.kcs_target(s.data, s.info)
            return v_star, kcs_gate(holding, s.info.succeeded, until_goal)
        tcp_pos, tcp_quat = env.tcp_pose(s.data)
        q = env.kinematic_params(s.data, s.info).q
        grasps = guided_grasps(s.info.guide, q)
        v_star = kcs_target(env.task.goal_sign, s.info.guide, tcp_pos, tcp_quat, q, grasps)
        return v_star, kcs_gate(env.holds(grasps, s.data), s.info.succeeded, until_goal)
    return jax.vmap(one)(state)


def kcs_gate(holding: jax.Array, reached: jax.Array, until_goal: bool) -> jax.Array:
    """Where L_kcs supervises: the held steps, with `until_goal` only those before the episode
    has reached its goal (past it the task's motion is done); [...] bool x2 -> [...] bool."""
    return holding & ~reached if until_goal else holding


def start(env: ArticulationEnv, keys: jax.Array, params: Any = None,
          guide: GuideFn | None = None) -> State:
    """Fresh envs [B], one per key, guided."""
    return guided(guide, params, jax.vmap(env.reset)(keys))


def _env_step(env: ArticulationEnv, guide: GuideFn | None, policy: Policy, params: Any,
              state: State, action: jax.Array, key: jax.Array
              ) -> tuple[State, State, dict[str, jax.Array]]:
    """One control step of the batch: the post-step state (reward and done from it and its
    guide), the state the next step acts on and the policy's decision there."""
    if guide is None:
        post = jax.vmap(env.conclude)(jax.vmap(lambda s, a: env.advance(s, a, False))(
            state, action))
        nxt = jax.vmap(env.autoreset)(post)
        return post, nxt, policy(params, nxt, key)
    post = jax.vmap(env.conclude)(guide(params, jax.vmap(env.advance)(state, action)))
    decision = policy(params, post, key)  # shares F_VLA with the guide above

    def restart() -> tuple[State, dict[str, jax.Array]]:
        fresh = guide(params, jax.vmap(env.autoreset)(post))
        return fresh, policy(params, fresh, key)

    nxt, decision = jax.lax.cond(jnp.any(post.done), restart, lambda: (post, decision))
    return post, nxt, decision


def run(env: ArticulationEnv, policy: Policy, params: Any, state: State, key: jax.Array,
        length: int, guide: GuideFn | None = None, record: RecordFn | None = None,
        kcs_until_goal: bool = False) -> tuple[State, Step, dict[str, jax.Array]]:
    """`length` steps from a batched state [B] (guided, as `start` gives it); returns the
    state after them, the steps [T, B, ...] (their L_kcs mask gated by `kcs_until_goal`) and
    the policy's decision on that state (its value bootstraps PPO's returns)."""
    key, k_first = jax.random.split(key)

    def body(carry, _):
        state, decision, key = carry
        key, k_next = jax.random.split(key)
        action = decision["action"]
        with jax.named_scope("kcs_target"):
            v_star, kcs_mask = kcs_targets(env, state, kcs_until_goal)
        with jax.named_scope("env"):
            post, nxt, next_decision = _env_step(env, guide, policy, params, state, action,
                                                 k_next)
        step = Step(obs=state.obs, decision=decision, v_star=v_star, kcs_mask=kcs_mask,
                    reward=post.reward, done=post.done, truncated=post.truncated,
                    metrics=post.metrics, record=record(state, action, post) if record else {})
        return (nxt, next_decision, key), step

    first = policy(params, state, k_first)
    (state, decision, _), steps = jax.lax.scan(body, (state, first, key), None, length=length)
    return state, steps, decision
