"""Physical grasping: the scripted motion (approach the handle, close the fingers, pull along
the joint) opens and closes drawers and opens doors in MJX under vmap."""

import jax
import numpy as np
import pytest

from sage_jax.algos import demos
from sage_jax.sim import tasks


@pytest.mark.parametrize("name", ["drawer", "drawer_close", "door"])
def test_scripted_expert_passes_the_success_threshold(name):
    env = tasks.make(name)
    keys = jax.random.split(jax.random.PRNGKey(20), 4)
    final, metrics = demos.run_expert(env, keys)
    success = np.asarray(metrics["episode_success"][-1])
    assert success.tolist() == [1.0, 1.0, 1.0, 1.0]
    assert np.all(np.asarray(metrics["blowup"]) == 0)


def test_without_closing_the_fingers_the_drawer_stays_shut():
    """Pull with open fingers: friction is what opens the drawer, not a kinematic attach."""
    env = tasks.make("drawer")

    class OpenHanded(demos.ScriptedExpert):
        def act(self, state):
            return super().act(state).at[6].set(-1.0)

    keys = jax.random.split(jax.random.PRNGKey(21), 4)
    _, metrics = demos.run_expert(env, keys, expert=OpenHanded(env))
    assert np.all(np.asarray(metrics["episode_success"][-1]) == 0)
