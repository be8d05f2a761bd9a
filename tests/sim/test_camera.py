"""Ray-cast camera against C MuJoCo's mj_ray, and the part point cloud."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from sage_jax import tasks
from sage_jax.concepts import transforms as tf
from sage_jax.sim import camera as cam


@pytest.mark.parametrize("name", ["drawer", "door"])
def test_depth_and_ids_match_mj_ray(name):
    env = tasks.make(name)
    camera = cam.Camera.from_model(env.mj_model, "front", 12, 10)
    scene = env.scene
    params = jax.jit(env.blueprint.sample)(jax.random.PRNGKey(11))
    layout = env.blueprint.layout(params)
    mj = mujoco.MjModel.from_xml_string(scene.instance_xml(layout))
    data = mujoco.MjData(mj)
    data.qpos[env._part_qadr] = 0.5 * mj.jnt_range[-1, 1]
    mujoco.mj_forward(mj, data)
    m = scene.fields(layout).apply(scene.mjx_model)
    d = jax.jit(mjx.kinematics)(m, mjx.make_data(m).replace(
        qpos=jnp.asarray(data.qpos, jnp.float32)))
    dist, geom = jax.jit(camera.cast)(m, d)
    image = jax.jit(camera.render)(m, d)
    assert image["depth"].shape == (10, 12) and image["seg"].shape == (10, 12)
    rng = np.random.default_rng(0)
    pixels = rng.choice(120, size=40, replace=False)
    geomid = np.zeros(1, np.int32)
    labels = set()
    ties = 0
    for p in pixels:
        ref = mujoco.mj_ray(mj, data, camera.origin.astype(np.float64),
                            camera.dirs[p].astype(np.float64), None, 1, -1, geomid)
        assert (int(geom[p]) >= 0) == (geomid[0] >= 0)
        if geomid[0] >= 0:
            np.testing.assert_allclose(dist[p], ref, atol=1e-4)
            # Different ids only where two surfaces touch at the hit point (a tie).
            ties += int(geom[p]) != int(geomid[0])
            depth = ref * float(camera.dirs[p] @ camera.forward)
            np.testing.assert_allclose(image["depth"].reshape(-1)[p], depth, atol=1e-4)
            labels.add(int(image["seg"].reshape(-1)[p]))
    assert ties <= 2
    assert cam.CARCASS in labels  # the sampled pixels hit the object, not only the floor
    seen = set(np.unique(np.asarray(image["seg"])).tolist())
    assert {cam.PART, cam.HANDLE} <= seen  # the moving part and its handle are in view


def test_point_cloud_draws_only_target_part_points():
    seg = jnp.array([[cam.PART, cam.CARCASS], [cam.HANDLE, cam.FLOOR]])
    points = jnp.arange(12.0).reshape(2, 2, 3)
    cloud, count = cam.part_point_cloud(jax.random.PRNGKey(0), points, seg, 64)
    assert cloud.shape == (64, 3) and int(count) == 2
    drawn = [tuple(p) for p in np.asarray(cloud).tolist()]
    part, handle = tuple(points[0, 0].tolist()), tuple(points[1, 0].tolist())
    assert set(drawn) == {part, handle}
    assert drawn.count(part) == drawn.count(handle) == 32  # the part is covered evenly
    none, zero = cam.part_point_cloud(jax.random.PRNGKey(0), points,
                                      jnp.full((2, 2), cam.FLOOR), 8)
    assert int(zero) == 0 and np.all(np.asarray(none) == np.asarray(points[0, 0]))


def test_env_camera_observation_shapes():
    env = tasks.make("drawer", camera=True, camera_width=8, camera_height=6)
    sizes = env.observation_size
    assert sizes["depth"] == (6, 8) and sizes["seg"] == (6, 8)
    assert "wrist_depth" not in sizes
    wrist = tasks.make("drawer", camera=True, wrist_camera=True, camera_width=8,
                       camera_height=6).observation_size
    assert wrist["wrist_depth"] == (6, 8) and wrist["wrist_seg"] == (6, 8)
    with pytest.raises(ValueError, match="wrist_camera needs camera=true"):
        tasks.make("drawer", wrist_camera=True)


def test_wrist_camera_rides_on_the_hand_and_matches_mj_ray():
    """At a moved hand, the wrist camera's pose is C MuJoCo's cam_xpos / cam_xmat, and its
    rays hit what mj_ray hits with the hand's own geoms excluded; the fingers are in view."""
    env = tasks.make("drawer")
    camera = cam.Camera.from_model(env.mj_model, "wrist", 12, 10, env.blueprint.part_names)
    hand = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_BODY, "hand")
    assert camera.body == hand
    params = jax.jit(env.blueprint.sample)(jax.random.PRNGKey(5))
    layout = env.blueprint.layout(params)
    mj = mujoco.MjModel.from_xml_string(env.scene.instance_xml(layout))
    data = mujoco.MjData(mj)
    data.qpos[env.hand.qadr] = [0.15, 0.03, -0.08, 0.3, 0.2, 0.4]
    mujoco.mj_forward(mj, data)
    m = env.scene.fields(layout).apply(env.scene.mjx_model)
    d = jax.jit(mjx.kinematics)(m, mjx.make_data(m).replace(
        qpos=jnp.asarray(data.qpos, jnp.float32)))
    cid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_CAMERA, "wrist")
    origin, forward, dirs = (np.asarray(x) for x in camera.pose(d))
    np.testing.assert_allclose(origin, data.cam_xpos[cid], atol=1e-5)
    np.testing.assert_allclose(forward, -data.cam_xmat[cid].reshape(3, 3)[:, 2], atol=1e-5)
    dist, geom = jax.jit(camera.cast)(m, d)
    geomid = np.zeros(1, np.int32)
    hits = 0
    for p in range(0, 120, 3):
        ref = mujoco.mj_ray(mj, data, origin.astype(np.float64), dirs[p].astype(np.float64),
                            None, 1, hand, geomid)
        assert (int(geom[p]) >= 0) == (geomid[0] >= 0)
        if geomid[0] >= 0:
            hits += 1
            np.testing.assert_allclose(dist[p], ref, atol=1e-4)
            assert mj.geom_bodyid[int(geom[p])] != hand
    assert hits > 20
    seen = jax.jit(cam.Camera.from_model(env.mj_model, "wrist", 32, 32, env.blueprint.part_names
                                         ).render)(m, d)["seg"]
    assert cam.GRIPPER in set(np.unique(np.asarray(seen)).tolist())


def test_env_part_point_cloud_lies_on_the_part():
    env = tasks.make("door")
    state = jax.jit(env.reset)(jax.random.PRNGKey(12))
    cloud, count = jax.jit(env.part_point_cloud, static_argnums=(2, 3))(
        state, jax.random.PRNGKey(0), 2048, 48)
    assert cloud.shape == (2048, 3) and int(count) > 50
    # Every point is within the door panel's box (plus the handle's standoff) in the world.
    ps = state.info.p_s
    # At the current P_k:
    part = env.blueprint.part_pose(ps, env.kinematic_params(state.data, state.info))
    rot = np.asarray(tf.quat_to_mat(part.quat))
    local = (np.asarray(cloud) - np.asarray(part.pos)) @ rot  # world -> part frame
    half = np.asarray(ps.part_extents)
    centre = np.array([-half[0], np.sign(local[:, 1].mean()) * half[1], 0.0])
    assert np.all(np.abs(local - centre) <= half + np.array([0.07, 0.01, 0.01]))


def test_patch_point_maps_rebuild_the_render_point_map():
    """The teacher's input: per-patch points from depth equal the ray-cast point map."""
    from sage_jax import tasks
    from sage_jax.expert.alignment import patch_point_maps

    env = tasks.make("drawer", camera=True, camera_width=16, camera_height=16)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    image = jax.jit(env.camera.render)(state.info.fields.apply(env.mjx_model), state.data)
    maps = np.asarray(jax.jit(lambda depth: patch_point_maps(env.camera, depth, 8))(
        image["depth"]))  # [4, 64·3]
    points = np.asarray(image["points"]) - env.camera.origin  # [16, 16, 3]
    hit = np.asarray(image["depth"]) > 0
    expected = np.where(hit[..., None], points, 0.0)
    expected = expected.reshape(2, 8, 2, 8, 3).swapaxes(1, 2).reshape(4, -1)
    np.testing.assert_allclose(maps, expected, atol=1e-4)


def test_segmentation_labels_only_the_target_part():
    env = tasks.make("storage_furniture")
    camera = cam.Camera.from_model(env.mj_model, "front", 48, 48, env.blueprint.part_names)
    state = jax.jit(env.reset)(jax.random.PRNGKey(1))
    m = state.info.fields.apply(env.mjx_model)
    d = jax.jit(mjx.kinematics)(m, state.data)
    render = jax.jit(camera.render)
    upper, door = (np.asarray(render(m, d, t)["seg"]) for t in (0, 2))
    target_labels = (cam.PART, cam.HANDLE)
    assert np.isin(upper, target_labels).any() and np.isin(door, target_labels).any()
    # The upper drawer's pixels are the carcass when the door is the target, and back.
    np.testing.assert_array_equal(door[np.isin(upper, target_labels)], cam.CARCASS)
    np.testing.assert_array_equal(upper[np.isin(door, target_labels)], cam.CARCASS)
