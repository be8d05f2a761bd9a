"""The rollout engine: with a guide, the guide and the reward are of the same post-step state;
the L_kcs mask with and without `kcs_until_goal`."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.algos import demos, rollout
from sage_jax.observation import PK_FRACTION


def exact_tracker(params, state):
    """A guide whose tracked P_k^t is read from the observation (the simulator's, exactly)."""
    info = state.info
    lo, hi = info.p_s.joint_range[:, 0], info.p_s.joint_range[:, 1]
    q = lo + state.obs["privileged"][:, PK_FRACTION] * (hi - lo)
    guide = info.guide.replace(q=q, tracked=jnp.ones_like(info.guide.tracked))
    return state.replace(info=info.replace(guide=guide))


def test_the_reward_reads_the_guide_of_its_own_state(env_fns):
    """The expert pulls the drawer, so P_k^t changes every step: a tracker exact on each
    observation has zero error only where the reward reads the guide of the same state."""
    env, _, _ = env_fns("drawer", tracking=True)
    rollout = demos.episode_rollout(env, demos.expert_policy(demos.ScriptedExpert(env)),
                                    guide=exact_tracker)
    _, metrics = rollout(jax.random.split(jax.random.PRNGKey(4), 4))
    assert float(np.mean(metrics["episode_success"][-1])) > 0.5  # the part moved
    np.testing.assert_allclose(metrics["tracking_error"], 0.0, atol=1e-5)


class _AlwaysHolding:
    """An env whose gripper holds the part in every state (the rest is the wrapped env's)."""

    def __init__(self, env):
        self._env = env

    def __getattr__(self, name):
        return getattr(self._env, name)

    def holding(self, data, info):
        return jnp.bool_(True)


@pytest.mark.heavy  # a reset program of its own; kcs_gate and the offline wiring are fast-tier
def test_kcs_until_goal_leaves_out_the_states_of_an_episode_past_its_goal(env_fns):
    env, reset, _ = env_fns("drawer", tracking=True)
    state = reset(jax.random.split(jax.random.PRNGKey(0), 2))
    state = state.replace(info=state.info.replace(succeeded=jnp.array([False, True])))
    held = _AlwaysHolding(env)
    masks = jax.jit(lambda s: tuple(rollout.kcs_targets(held, s, g)[1] for g in (False, True)))
    always, until_goal = masks(state)
    np.testing.assert_array_equal(always, [True, True])
    np.testing.assert_array_equal(until_goal, [True, False])
