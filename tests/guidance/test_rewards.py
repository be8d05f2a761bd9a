"""φ_prog, Dist, φ_afford, R_AC and r_t: hand-computed values and properties."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sage_jax.concepts import transforms as tf
from sage_jax.guidance import rewards as R
from sage_jax.sim.env import joint_success

floats = st.floats(-2.0, 2.0, allow_nan=False)
vec3 = st.lists(floats, min_size=3, max_size=3).map(lambda v: jnp.asarray(v, jnp.float32))
quat = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: sum(x * x for x in q) > 0.1).map(
    lambda q: jnp.asarray(q, jnp.float32) / jnp.linalg.norm(jnp.asarray(q, jnp.float32)))


def test_phi_prog_hand_values():
    # ΔP = 0.2, goal 0.5, σ = 1: exp(-(0.3)²) = exp(-0.09) = 0.913931
    assert float(R.phi_prog(jnp.float32(0.2), 0.5, 1.0)) == pytest.approx(0.913931, abs=1e-6)
    # σ = 0.5: exp(-0.09 / 0.5) = exp(-0.18) = 0.835270
    assert float(R.phi_prog(jnp.float32(0.2), 0.5, 0.5)) == pytest.approx(0.835270, abs=1e-6)


def test_pose_distance_hand_values():
    p1, p2 = jnp.zeros(3), jnp.array([0.3, 0.4, 0.0])  # ‖Δp‖² = 0.25
    q1 = jnp.array([1.0, 0, 0, 0])
    q2 = tf.axis_angle_quat(jnp.array([0.0, 0, 1]), jnp.float32(math.pi / 2))  # θ = π/2
    # sqrt(1·0.25 + 0.1·(π/2)²) = sqrt(0.25 + 0.246740) = 0.704798
    d = tf.pose_distance(p1, q1, p2, q2, w_p=1.0, w_q=0.1)
    assert float(d) == pytest.approx(0.704798, abs=1e-5)


def test_phi_afford_takes_the_best_grasp():
    tcp_p, tcp_q = jnp.zeros(3), jnp.array([1.0, 0, 0, 0])
    gp = jnp.array([[1.0, 0, 0], [0.0, 0.5, 0]])
    gq = jnp.stack([tcp_q, -tcp_q])  # the second is the same orientation, double cover
    # best: Dist = 0.5 -> exp(-0.5 / 1) = 0.606531
    assert float(R.phi_afford(tcp_p, tcp_q, gp, gq)) == pytest.approx(0.606531, abs=1e-6)


def test_concept_and_total_reward_hand_values():
    r_ac = R.concept_reward(jnp.float32(0.5), jnp.float32(0.25), 2.0, 1.0)  # 2·0.5 + 0.25
    assert float(r_ac) == pytest.approx(1.25)
    # 0.8·1 + 0.2·1.25 = 1.05 ; 0.8·0 + 0.2·1.25 = 0.25
    assert float(R.total_reward(jnp.bool_(True), r_ac, 0.8)) == pytest.approx(1.05)
    assert float(R.total_reward(jnp.bool_(False), r_ac, 0.8)) == pytest.approx(0.25)


@settings(max_examples=60, deadline=None)
@given(floats, floats, st.floats(0.05, 5.0))
def test_phi_prog_bounded_one_at_goal_and_decreasing(dpk, goal, sigma):
    value = float(R.phi_prog(jnp.float32(dpk), jnp.float32(goal), sigma))
    assert 0.0 <= value <= 1.0
    assert float(R.phi_prog(jnp.float32(goal), jnp.float32(goal), sigma)) == 1.0
    further = dpk + 0.1 * np.sign(dpk - goal) if dpk != goal else dpk + 0.1
    assert float(R.phi_prog(jnp.float32(further), jnp.float32(goal), sigma)) <= value + 1e-7


@settings(max_examples=60, deadline=None)
@given(vec3, quat, vec3, quat)
def test_pose_distance_symmetric_zero_and_double_cover(p1, q1, p2, q2):
    d = float(tf.pose_distance(p1, q1, p2, q2))
    assert d >= 0
    assert float(tf.pose_distance(p2, q2, p1, q1)) == pytest.approx(d, abs=1e-5)
    assert float(tf.pose_distance(p1, -q1, p2, q2)) == pytest.approx(d, abs=1e-5)
    assert float(tf.pose_distance(p1, q1, p1, q1)) == pytest.approx(0.0, abs=2e-3)


@settings(max_examples=40, deadline=None)
@given(vec3, quat, st.lists(vec3, min_size=1, max_size=4), st.floats(0.1, 3.0))
def test_phi_afford_bounded(p, q, grasps, rho):
    gp = jnp.stack(grasps)
    gq = jnp.tile(q, (gp.shape[0], 1))
    value = float(R.phi_afford(p, q, gp, gq, rho))
    assert 0.0 <= value <= 1.0


def test_success_thresholds():
    rng = jnp.array([0.0, 0.3])
    assert bool(joint_success(jnp.float32(0.16), 1.0, rng))
    assert not bool(joint_success(jnp.float32(0.14), 1.0, rng))
    assert bool(joint_success(jnp.float32(-0.16), -1.0, rng))
    assert bool(joint_success(jnp.float32(0.02), 1.0, rng, "absolute"))
    with pytest.raises(ValueError, match="allowed: half_range, absolute"):
        joint_success(jnp.float32(0.0), 1.0, rng, "bogus")


def test_reward_config_rejects_bad_values():
    with pytest.raises(ValueError, match=r"'sigma' must be in \(0.0, inf\]"):
        R.RewardConfig(sigma=0.0)
    with pytest.raises(ValueError, match="allowed: concept, sparse"):
        R.RewardConfig(mode="dense")


def test_rewards_jit_and_vmap_over_batch():
    b, k = 5, 6
    key = jax.random.PRNGKey(0)
    tcp_p = jax.random.normal(key, (b, 3))
    tcp_q = jnp.tile(jnp.array([1.0, 0, 0, 0]), (b, 1))
    gp = jax.random.normal(key, (b, k, 3))
    gq = jnp.tile(jnp.array([0.0, 0, 0, 1]), (b, k, 1))
    out = jax.jit(jax.vmap(R.phi_afford))(tcp_p, tcp_q, gp, gq)
    assert out.shape == (b,)
    prog = jax.jit(jax.vmap(R.phi_prog, in_axes=(0, None, None)))(jnp.linspace(0, 1, b), 0.5,
                                                                   1.0)
    assert prog.shape == (b,)
