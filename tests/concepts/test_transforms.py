"""Rotation helpers against each other and against MuJoCo's own conversions."""

import jax.numpy as jnp
import mujoco
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sage_jax.concepts import transforms as tf

angles = st.floats(-3.0, 3.0)
pitches = st.floats(-1.5, 1.5)


@settings(max_examples=40, deadline=None)
@given(angles, pitches, angles)
def test_euler_quat_mat_agree(yaw, pitch, roll):
    mat = tf.euler_zyx_to_mat(yaw, pitch, roll)
    q = tf.euler_zyx_to_quat(yaw, pitch, roll)
    np.testing.assert_allclose(tf.quat_to_mat(q), mat, atol=1e-5)
    ref = np.zeros(9)
    mujoco.mju_quat2Mat(ref, np.asarray(q, np.float64))
    np.testing.assert_allclose(ref.reshape(3, 3), mat, atol=1e-5)
    np.testing.assert_allclose(tf.mat_to_euler_zyx(mat), [yaw, pitch, roll], atol=1e-3)
    back = tf.mat_to_quat(mat)
    np.testing.assert_allclose(jnp.abs(jnp.dot(back, q)), 1.0, atol=1e-5)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3))
def test_axis_angle_round_trip(v):
    v = jnp.asarray(v, jnp.float32)
    if float(jnp.linalg.norm(v)) > 3.1:
        v = v / jnp.linalg.norm(v) * 3.0
    np.testing.assert_allclose(tf.quat_to_axis_angle(tf.axis_angle_to_quat(v)), v, atol=1e-4)


def test_axis_angle_is_finite_at_zero():
    np.testing.assert_allclose(tf.axis_angle_to_quat(jnp.zeros(3)), [1, 0, 0, 0])
    np.testing.assert_allclose(tf.quat_to_axis_angle(jnp.array([1.0, 0, 0, 0])), [0, 0, 0])
