"""Structural and manipulation blueprints: sampling, P_s, G_set and v*."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mujoco import mjx

from sage_jax.concepts import blueprints as bp
from sage_jax.concepts import library
from sage_jax.concepts import transforms as tf
from sage_jax.sim import mjcf

CONCEPTS = sorted(library.CONCEPTS)
seeds = st.integers(0, 2**31 - 1)


@pytest.mark.parametrize("concept", CONCEPTS)
def test_sampling_is_deterministic_within_range(concept):
    b = library.get(concept)
    p1, p2 = b.sample(jax.random.PRNGKey(3)), b.sample(jax.random.PRNGKey(3))
    for g, group in b.param_ranges.items():
        for n, (lo, hi) in group.items():
            assert float(p1[g][n]) == float(p2[g][n])
            assert lo <= float(p1[g][n]) <= hi


@pytest.mark.parametrize("concept", CONCEPTS)
def test_grasp_set_shapes_units_and_motion(concept):
    b = library.get(concept)
    p = b.sample(jax.random.PRNGKey(4))
    ps = b.structural_params(p)
    g0 = b.grasp_set(p, ps, bp.KinematicParams(q=jnp.float32(0.0)))
    assert g0.pos.shape == (6, 3) and g0.quat.shape == (6, 4)
    np.testing.assert_allclose(jnp.linalg.norm(g0.quat, axis=-1), 1.0, atol=1e-5)
    # Every grasp approaches along the direction its asset declares (in the handle frame).
    declared = tf.quat_to_mat(ps.handle_quat) @ jnp.asarray(b.handle.approach)
    approach = jax.vmap(lambda q: tf.quat_to_mat(q)[:, 0])(g0.quat)
    np.testing.assert_allclose(approach @ declared, 1.0, atol=1e-5)
    # ... and closes the fingers across it.
    fingers = jax.vmap(lambda q: tf.quat_to_mat(q)[:, 2])(g0.quat)
    np.testing.assert_allclose(fingers @ declared, 0.0, atol=1e-5)
    q1 = jnp.float32(0.5 * ps.joint_range[1])
    g1 = b.grasp_set(p, ps, bp.KinematicParams(q=q1))
    moved = jnp.linalg.norm(g1.pos - g0.pos, axis=-1)
    assert bool(jnp.all(moved > 0.03))


@settings(max_examples=25, deadline=None)
@given(seeds, st.sampled_from(CONCEPTS), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
def test_v_star_unit_and_constrained(seed, concept, dx, dy, dz):
    b = library.get(concept)
    ps = b.structural_params(b.sample(jax.random.PRNGKey(seed)))
    point = ps.handle_pos + 0.1 * jnp.array([dx, dy, dz])
    v = bp.interaction_direction(ps, point, 1.0)
    radius = point - ps.axis_origin
    radial = radius - jnp.dot(radius, ps.axis_dir) * ps.axis_dir
    if bool(ps.revolute) and float(jnp.linalg.norm(radial)) < 1e-3:
        return  # on the hinge axis v* is undefined (zero)
    assert float(jnp.linalg.norm(v)) == pytest.approx(1.0, abs=1e-5)
    if not bool(ps.revolute):
        assert float(jnp.abs(jnp.dot(v, ps.axis_dir))) == pytest.approx(1.0, abs=1e-5)
    else:
        assert float(jnp.dot(v, ps.axis_dir)) == pytest.approx(0.0, abs=1e-5)
        assert float(jnp.dot(v, radial)) == pytest.approx(0.0, abs=1e-4)
    # Opening and closing point opposite ways.
    np.testing.assert_allclose(bp.interaction_direction(ps, point, -1.0), -v, atol=1e-6)


@pytest.mark.parametrize("concept", CONCEPTS)
def test_v_star_is_the_grasp_point_velocity_in_mjx(concept):
    """v* equals the (central) finite difference of the grasp point when MJX moves the joint."""
    b = library.get(concept)
    scene = mjcf.build(b)
    bodies, _, joints = scene.layout_names

    @functools.partial(jax.jit, static_argnums=0)
    def part_pose(target, fields, q):
        part = scene.body_ids[bodies.index(b.part_names[target])]
        joint = scene.joint_ids[joints.index(b.joint_names[target])]
        m = fields.apply(scene.mjx_model)
        d = mjx.make_data(m)
        d = mjx.kinematics(m, d.replace(qpos=d.qpos.at[scene.mj_model.jnt_qposadr[joint]].set(q)))
        return d.xpos[part], d.xquat[part]

    for seed in range(3 * len(b.parts)):
        p = b.sample(jax.random.PRNGKey(seed))
        ps = b.structural_params(p)
        part_pose_at = functools.partial(part_pose, int(b.target(p)))
        fields = scene.fields(b.layout(p))
        q = 0.3 * ps.joint_range[1]
        grasp = b.grasp_set(p, ps, bp.KinematicParams(q=q)).pos[0]
        pos, quat = part_pose_at(fields, q)
        local = tf.quat_rotate(tf.quat_conj(quat), grasp - pos)
        eps = 1e-2

        def world(dq, fields=fields, q=q, local=local, part_pose_at=part_pose_at):
            x, r = part_pose_at(fields, q + dq)
            return x + tf.quat_rotate(r, local)

        fd = (world(eps) - world(-eps)) / (2 * eps)
        v = bp.interaction_direction(ps, grasp, 1.0)
        np.testing.assert_allclose(fd / jnp.linalg.norm(fd), v, atol=1e-3)


def test_v_star_jit_vmap():
    b = library.get("revolute_door")
    ps = jax.vmap(lambda k: b.structural_params(b.sample(k)))(
        jax.random.split(jax.random.PRNGKey(0), 8))
    v = jax.jit(jax.vmap(bp.interaction_direction, in_axes=(0, 0, None)))(ps, ps.handle_pos, 1.0)
    assert v.shape == (8, 3)


def test_the_wardrobes_doors_open_away_from_each_other_above_its_drawer():
    """Left door (+y half), right door (-y half), each swinging out about its outer edge; the
    drawer below both slides straight out (-x). Object frame: the pose is the identity."""
    b = library.get("wardrobe")
    p = b.sample(jax.random.PRNGKey(0))
    p = {**p, "pose": {k: jnp.float32(0.0) for k in p["pose"]}}
    w, h = float(p["carcass"]["width"]), float(p["carcass"]["height"])

    def handle(part, fraction):
        q = {**p, "target": {"part": jnp.float32(part)}}
        ps = b.structural_params(q)
        kp = bp.KinematicParams(q=jnp.float32(fraction) * ps.joint_range[1])
        return np.asarray(b.grasp_set(q, ps, kp).pos.mean(0)), ps

    for part, side in ((0, 1.0), (1, -1.0)):
        shut, ps = handle(part, 0.0)
        opened, _ = handle(part, 0.5)
        assert bool(ps.revolute) and shut[2] > 0.3 * h
        assert 0.0 < side * shut[1] < 0.25 * w  # the handle by the meeting edges
        assert side * float(ps.axis_origin[1]) == pytest.approx(0.5 * w, abs=1e-5)
        assert opened[0] < shut[0] - 0.05 and side * opened[1] > side * shut[1] + 0.05
    shut, ps = handle(2, 0.0)
    opened, _ = handle(2, 0.5)
    assert not bool(ps.revolute) and shut[2] < 0.3 * h
    np.testing.assert_allclose(opened - shut, [-0.5 * float(ps.joint_range[1]), 0, 0], atol=1e-5)
