"""Rollouts of a policy in a batch of envs, as one `lax.scan` over T control steps."""

from __future__ import annotations

from collections.abc import Callable

import jax

from sage_jax.nn.distributions import DiagNormal
from sage_jax.sim.env import ArticulationEnv, State
from sage_jax.types import PyTreeNode

PolicyApply = Callable[[dict, dict], tuple[DiagNormal, jax.Array]]
# (params, batched state) -> the state with the concept expert's guide (sim/env.py's Guide).
GuideFn = Callable[[dict, State], State]


def guided(guide: GuideFn | None, params: dict, state: State) -> State:
    """The state with the guide the concept expert estimates from its observation; as it is
    without an expert (the simulator's instance guides)."""
    return state if guide is None else guide(params, state)


class Transition(PyTreeNode):
    """One control step of B envs (stacked to [T, B, ...] by the scan): the observation the
    action was taken on, the action, its log-probability and value, what the env returned, and
    v* at that state (the kinematic-constraint target)."""

    obs: dict[str, jax.Array]
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array
    truncated: jax.Array
    v_star: jax.Array
    kcs_mask: jax.Array
    metrics: dict[str, jax.Array]


def rollout(env: ArticulationEnv, apply: PolicyApply, params: dict, state: State,
            key: jax.Array, length: int, guide: GuideFn | None = None
            ) -> tuple[State, Transition, jax.Array]:
    """Run `length` steps from a batched state [B]; returns the final state, the transitions
    [T, B, ...] and the value of the final observation [B]. With `guide`, every state is
    guided by the concept expert's estimate before it is stepped (at the top of the step, so
    XLA shares F_VLA between the guide and the policy); the returned state is the env's own,
    unguided, and the final value is taken on its guided observation."""
    step = jax.vmap(env.step)
    kcs_target = jax.vmap(env.kcs_target)

    def body(carry, _):
        state, key = carry
        key, sub = jax.random.split(key)
        with jax.named_scope("concept_expert"):
            state = guided(guide, params, state)
        with jax.named_scope("policy"):
            dist, value = apply(params, state.obs)
            action = dist.sample(sub)
        with jax.named_scope("env"):
            nxt = step(state, action)
        v_star, engaged = kcs_target(state.data, state.info)
        tr = Transition(obs=state.obs, action=action, log_prob=dist.log_prob(action),
                        value=value, reward=nxt.reward, done=nxt.done, truncated=nxt.truncated,
                        v_star=v_star, kcs_mask=engaged, metrics=nxt.metrics)
        return (nxt, key), tr

    (state, _), transitions = jax.lax.scan(body, (state, key), None, length=length)
    _, last_value = apply(params, guided(guide, params, state).obs)
    return state, transitions, last_value
