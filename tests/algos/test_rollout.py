"""The rollout engine: with a guide, the guide and the reward are of the same post-step state;
the L_kcs mask with and without `kcs_until_goal`."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.algos import rollout
from sage_jax.guidance import guide as guidance
from tests.algos.episodes import expert_recording


def test_the_reward_reads_the_guide_of_its_own_state():
    """The expert pulls the drawer, so P_k^t changes every step: a tracker exact on each
    observation has zero error only where the reward reads the guide of the same state."""
    steps = expert_recording("drawer").steps
    assert float(np.mean(steps["episode_success"][-1])) > 0.5  # the part moved
    np.testing.assert_allclose(steps["tracking_error"], 0.0, atol=1e-5)
    np.testing.assert_allclose(steps["p_k_estimated"], steps["p_k"], atol=1e-5)


def test_the_kcs_mask_holds_where_the_guide_s_grasp_is(env_fns):
    """At the true grasp with the fingers closed the simulator says the gripper holds the part;
    L_kcs supervises there under the true guide, not under a guide whose object sits 5 cm off
    (its G_set is elsewhere): the mask reads the guide, not the simulator's holding flag."""
    env, reset, _ = env_fns("drawer")  # test_env's compiled reset
    state = reset(jax.random.split(jax.random.PRNGKey(6), 4))

    def grasping(s):
        g_pos, _ = env.nearest_grasp(s.data, s.info)
        qpos = s.data.qpos.at[env.hand.qadr[:3]].set(g_pos - env.hand.tcp_home)
        qpos = qpos.at[env.hand.finger_qadr].set(0.2 * env.hand.finger_open)
        ctrl = s.data.ctrl.at[-2:].set(0.0)  # the fingers commanded shut
        return s.replace(data=s.data.replace(qpos=qpos, ctrl=ctrl))

    def shifted(s):
        params = s.info.params
        params = {**params, "pose": {**params["pose"], "x": params["pose"]["x"] + 0.05}}
        guide = guidance.true_guide(env.blueprint, params,
                                    env.blueprint.structural_params(params), s.info.q0)
        return s.replace(info=s.info.replace(guide=guide))

    @jax.jit
    def masks(state):
        held = jax.vmap(grasping)(state)
        return (jax.vmap(env.holding)(held.data, held.info), rollout.kcs_targets(env, held)[1],
                rollout.kcs_targets(env, jax.vmap(shifted)(held))[1])

    simulator, true_guide, off_guide = (np.asarray(m) for m in masks(state))
    assert simulator.all() and true_guide.all()
    assert not off_guide.any()


class _AlwaysHolding:
    """An env whose gripper holds the part in every state (the rest is the wrapped env's)."""

    def __init__(self, env):
        self._env = env

    def __getattr__(self, name):
        return getattr(self._env, name)

    def holds(self, grasps, data):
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
