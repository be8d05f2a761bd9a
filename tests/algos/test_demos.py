"""Physical grasping: the scripted motion (approach the handle, close the fingers, pull along
the joint) opens and closes drawers and opens doors in MJX under vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax import tasks
from sage_jax.algos import demos
from tests.algos.episodes import expert_recording


@pytest.mark.heavy
def test_without_closing_the_fingers_the_drawer_stays_shut():
    """Pull with open fingers: friction is what opens the drawer, not a kinematic attach."""
    env = tasks.make("drawer")

    class OpenHanded(demos.ScriptedExpert):
        def act(self, state):
            return super().act(state).at[6].set(-1.0)

    keys = jax.random.split(jax.random.PRNGKey(21), 4)
    _, metrics = demos.run_expert(env, keys, expert=OpenHanded(env))
    assert np.all(np.asarray(metrics["episode_success"][-1]) == 0)


@pytest.mark.parametrize("name", ["drawer", *(pytest.param(n, marks=pytest.mark.heavy)
                                              for n in ("drawer_close", "door"))])
def test_scripted_expert_succeeds_closing_its_fingers_once(name):
    """With the SFT warm-up's action noise the expert passes the success threshold on every
    instance, and its finger command changes about once an episode (closing on the handle),
    not each time the pull drifts the TCP a few millimetres or the part reaches its limit:
    that chatter is what no camera student can imitate. 16 instances: the door's expert
    regrasps on about one in eight (both engines: a mean of 1.25 changes)."""
    steps = expert_recording(name, num_envs=16).steps
    # The command is ±1 and the noise 0.1·N(0, 1): the recorded action's sign is the command.
    fingers = np.sign(steps["action"][..., 6])
    changes = (np.diff(fingers, axis=0) != 0).sum(axis=0)
    assert changes.mean() <= 1.5, changes
    assert steps["episode_success"][-1].tolist() == [1.0] * 16  # latched
    assert np.all(steps["blowup"] == 0)


@pytest.mark.parametrize("a, b, meets", [
    ((-1.0, 0.5), (2.0, 0.5), True),     # straight through
    ((-1.0, 2.0), (2.0, 2.0), False),    # passes beside
    ((0.5, 0.5), (3.0, 3.0), True),      # starts inside
    ((-2.0, 0.5), (-1.0, 0.5), False),   # stops short
    ((0.5, -1.0), (0.5, 2.0), True),     # along one axis only (d_x = 0)
    ((1.5, -1.0), (1.5, 2.0), False)])
def test_a_segment_meets_a_box_where_it_crosses_it(a, b, meets):
    lo, hi = jnp.zeros(2), jnp.ones(2)
    assert bool(demos._segment_meets_box(jnp.asarray(a), jnp.asarray(b), lo, hi)) == meets


def test_success_is_split_by_the_target_part_s_instruction():
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    solved = np.array([True, False, True, True])
    door_only = tasks.make("storage_furniture", params={"target": {"part": 2.5}})
    assert demos.success_by_instruction(door_only, keys, solved) == {
        "open the upper drawer": (0, 0), "open the lower drawer": (0, 0),
        "open the cabinet door": (3, 4)}
    both = tasks.make("storage_furniture", params={"target": {"part": (0.0, 1.99)}})
    split = demos.success_by_instruction(both, jax.random.split(jax.random.PRNGKey(1), 64),
                                         np.ones(64, bool))
    assert split["open the cabinet door"] == (0, 0)
    assert 0 < split["open the upper drawer"][1] < 64
    assert split["open the upper drawer"][1] + split["open the lower drawer"][1] == 64
    assert demos.success_by_instruction(tasks.make("drawer"), keys, solved) == {}
