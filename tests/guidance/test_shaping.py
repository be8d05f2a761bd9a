"""The guidance switches beside the paper's forms: one-sided φ_prog, potential-based shaping
(its return telescopes and no potential difference spans an autoreset), the terminal success
signal, and GRPO's split advantage."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sage_jax.algos import grpo
from sage_jax.guidance import rewards as R

# One env for every test here (one compile): shaped, with the terminal success signal.
SHAPED = (("shaping", "potential"), ("lambda_shape", 0.5), ("success", "terminal"))


@settings(max_examples=50, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.sampled_from([-0.5, 0.5]),
       st.floats(0.01, 2.0))
def test_one_sided_progress_is_monotone_toward_the_goal_and_one_past_it(a, b, goal, sigma):
    lo, hi = sorted((a, b))
    toward = lambda x: x * np.sign(goal)  # noqa: E731
    phi = lambda x: float(R.phi_prog_one_sided(jnp.float32(x), jnp.float32(goal), sigma))  # noqa: E731
    near, far = (lo, hi) if toward(lo) <= toward(hi) else (hi, lo)
    assert phi(near) <= phi(far) + 1e-7
    assert phi(goal) == 1.0 and phi(2 * goal) == 1.0
    assert 0.0 <= phi(lo) <= 1.0
    # Below the goal it is the paper's two-sided form.
    if toward(lo) < abs(goal):
        assert phi(lo) == pytest.approx(float(R.phi_prog(jnp.float32(lo), goal, sigma)), rel=1e-5)


def test_the_shaped_return_telescopes_and_no_potential_spans_an_autoreset(env_fns):
    """Episodes of 4 steps under random actions: each episode's dense return is
    λ·(Φ(s_T) − Φ(s_0)) (γ = 1), with Φ(s_0) of its own first state — the first step after an
    autoreset differences against the new episode's first state, not the last one's."""
    env, reset, step = env_fns("drawer", reward=SHAPED, episode_steps=4)
    state = reset(jax.random.split(jax.random.PRNGKey(1), 2))
    actions = jax.random.uniform(jax.random.PRNGKey(2), (8, 2, 7), minval=-1, maxval=1)
    first, dense, phi, done = [state.info.potential], [], [], []
    for a in actions:
        state = step(state, a)
        dense.append(state.metrics["reward_dense"])
        phi.append(state.metrics["r_ac"])
        done.append(state.done)
        first.append(state.info.potential)  # after an autoreset: Φ of the new first state
    dense, phi, done = map(np.asarray, (dense, phi, done))
    assert done[3].all() and done[7].all() and not done[:3].any()
    np.testing.assert_allclose(dense[:4].sum(0), 0.5 * (phi[3] - np.asarray(first[0])),
                               rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(dense[4:].sum(0), 0.5 * (phi[7] - np.asarray(first[4])),
                               rtol=1e-5, atol=1e-6)
    assert not np.allclose(np.asarray(first[4]), phi[3])  # a fresh object: a new potential
    assert np.ptp(phi[:4], axis=0).max() > 1e-4  # the actions moved Φ: the check has teeth


def test_terminal_success_pays_once_at_the_episodes_end(env_fns):
    env, reset, _ = env_fns("drawer", reward=SHAPED, episode_steps=4)
    state = jax.tree.map(lambda x: x[0], reset(jax.random.split(jax.random.PRNGKey(0), 1)))
    span = state.info.p_s.joint_range[1] - state.info.p_s.joint_range[0]
    opened = env.with_part_position(state, state.info.q0 + 0.8 * span)
    terms = jax.jit(env.reward_terms)
    mid, end = terms(opened.data, opened.info, False), terms(opened.data, opened.info, True)
    assert float(mid["success"]) == float(end["success"]) == 1.0
    assert float(mid["reward_success"]) == 0.0
    assert float(end["reward_success"]) == pytest.approx(0.8)
    # Latched: an episode that succeeded earlier is paid at its end even if the part fell back.
    latched = state.info.replace(succeeded=jnp.asarray(True))
    assert float(terms(state.data, latched, True)["reward_success"]) == pytest.approx(0.8)
    assert float(terms(state.data, state.info, True)["reward_success"]) == 0.0


def test_split_advantages_rank_an_all_fail_group_at_the_dense_rewards_own_scale():
    success = jnp.array([0.0, 0.0, 0.0, 0.0, 4.0, 0.0, 8.0, 4.0])
    dense = jnp.array([0.1, 0.2, 0.3, 0.4, 1.0, 0.2, 1.5, 1.2])
    split = grpo.split_advantages(success, dense, 4)
    whole = grpo.group_advantages(success + dense, 4)
    centred = dense - dense.mean()
    # All-fail group: its dense differences as they are (a spread of 0.3, so a weight on the
    # dense reward sets its scale), not blown up to unit scale (a spread of 2.7).
    np.testing.assert_allclose(split[:4], centred[:4], rtol=1e-5)
    assert float(np.ptp(whole[:4])) == pytest.approx(2.683, abs=1e-3)
    assert float(np.ptp(split[:4])) == pytest.approx(0.3, rel=1e-5)
    np.testing.assert_allclose(grpo.split_advantages(success, 10 * dense, 4)[:4],
                               10 * centred[:4], rtol=1e-5)
    # Without a dense part the split equals the whole return's group advantage.
    np.testing.assert_allclose(grpo.split_advantages(success, jnp.zeros(8), 4),
                               grpo.group_advantages(success, 4), rtol=1e-6)
    diag = grpo.all_fail_diagnostics(jnp.array([0, 0, 0, 0, 1, 0, 1, 1.0]), split, 4)
    assert float(diag["all_fail_groups"]) == 0.5
    assert float(diag["all_fail_advantage"]) == pytest.approx(
        float(jnp.abs(centred[:4]).mean()), rel=1e-5)


def test_split_group_centres_the_dense_part_on_its_groups_mean():
    # Two all-fail groups whose dense returns differ by an offset (one part's guidance pays
    # more than another's): centred over the batch, every trajectory of the lower group gets
    # a negative advantage; centred in its group, only the ranking inside it remains.
    success = jnp.zeros(8)
    dense = jnp.array([0.1, 0.2, 0.3, 0.4, 3.1, 3.2, 3.3, 3.4])
    batch = grpo.split_advantages(success, dense, 4)
    group = grpo.split_advantages(success, dense, 4, centre_dense_in_group=True)
    assert bool(jnp.all(batch[:4] < -1.0))
    np.testing.assert_allclose(group, jnp.tile(jnp.array([-0.15, -0.05, 0.05, 0.15]), 2),
                               atol=1e-6)
    # The success part is standardised within its group either way.
    success = jnp.array([0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(grpo.split_advantages(success, jnp.zeros(8), 4, 1e-6, True),
                               grpo.group_advantages(success, 4), rtol=1e-6)


def test_balance_parts_gives_every_part_the_batchs_advantage_scale():
    # A drawer's groups ranked by success (unit advantages), a door's by a small dense spread:
    # balanced, the door's trajectories carry the same RMS as the drawer's, rankings kept.
    advantage = jnp.array([1.5, -0.5, -0.5, -0.5, 0.2, -0.2, 0.1, -0.1])
    part = jnp.array([0, 0, 0, 0, 2, 2, 2, 2])
    balanced = grpo.balance_parts(advantage, part, 3)
    rms = float(jnp.sqrt(jnp.mean(advantage ** 2)))
    for p in (0, 2):
        np.testing.assert_allclose(jnp.sqrt(jnp.mean(balanced[part == p] ** 2)), rms, rtol=1e-5)
    np.testing.assert_array_equal(jnp.argsort(balanced[4:]), jnp.argsort(advantage[4:]))
    assert float(balanced[4] / balanced[6]) == pytest.approx(2.0, rel=1e-5)
    # One part: as it was; a part with nothing to rank stays at 0.
    np.testing.assert_allclose(grpo.balance_parts(advantage, jnp.zeros(8, int), 1), advantage,
                               rtol=1e-5)
    silent = jnp.array([1.5, -0.5, -0.5, -0.5, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(grpo.balance_parts(silent, part, 3)[4:], 0.0)
