"""The start-of-episode guidance table: φ_afford as the reward defines it, a row per part."""

import jax
import numpy as np
import pytest

from experiments import start_guidance
from sage_jax import tasks
from sage_jax.guidance.rewards import phi_afford


def test_start_terms_are_the_rewards_own_phi_afford_at_the_first_state():
    env = tasks.make("drawer")
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    terms = start_guidance.start_terms(env, keys, rho=0.1)
    state = env.reset(keys[0])
    grasps = env.grasp_set(state.data, state.info)
    expected = phi_afford(*env.tcp_pose(state.data), grasps.pos, grasps.quat, rho=0.1)
    assert terms["phi_afford"][0] == pytest.approx(float(expected), rel=1e-4)
    assert np.all(terms["angle_term"] >= 0) and np.all(terms["distance"] > 0.1)
    np.testing.assert_allclose(terms["phi_afford"], np.exp(-terms["dist"] / 0.1), rtol=1e-5)


def test_the_command_line_names_a_bad_task_or_width(capsys):
    with pytest.raises(SystemExit):
        start_guidance.main(["--tasks", "cupboard"])
    assert "unknown task(s) ['cupboard']" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        start_guidance.main(["--rho", "0"])
    assert "give a kernel width > 0" in capsys.readouterr().err
