"""Staged tasks on free objects: the stage advances only when its test holds and never falls
back, the place test on hand-placed states, R_AC never drops as a stage is done, untouched
objects stay at rest, and the staged expert solves every staged task (heavy)."""

import os
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from sage_jax import tasks
from sage_jax.algos import demos
from sage_jax.concepts.assets import Grasps
from sage_jax.concepts.free_objects import TABLE
from sage_jax.guidance.rewards import RewardConfig, StagedReward, staged_phi
from sage_jax.sim import mjcf
from sage_jax.types import EpisodeContext

CUBE, CAN = 0, 1  # move_near's objects


@pytest.fixture(scope="module")
def move_near():
    """move_near's env, one reset instance, and jitted (data, info) -> view / stage / success."""
    env = tasks.make("move_near")
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    view = jax.jit(env.view)
    advance = jax.jit(lambda d, i: env.advance_stage(i.stage, env.view(d, i)))
    return env, state, view, advance, jax.jit(env.success)


def _placed(env, state, cube_pos, grip: bool, at_grasp: bool = True):
    """The state with the cube's free joint at `cube_pos` [3] (upright), the TCP at its first
    grasp (or 20 cm above) and the fingers commanded shut and closed on it (`grip`) or open."""
    qpos = state.data.qpos
    adr = int(env._object_qadr[CUBE])
    qpos = qpos.at[adr:adr + 7].set(jnp.concatenate([jnp.asarray(cube_pos), state.data.qpos[
        adr + 3:adr + 7]]))
    data = state.data.replace(qpos=qpos)
    grasp = env.view(data, state.info).grasps.pos[CUBE, 0]
    tcp = grasp if at_grasp else grasp + jnp.array([0.0, 0.0, 0.2])
    qpos = qpos.at[env.hand.qadr[:3]].set(tcp - env.hand.tcp_home)
    fingers = 0.4 * env.hand.finger_open if grip else env.hand.finger_open
    qpos = qpos.at[env.hand.finger_qadr].set(fingers)
    ctrl = data.ctrl.at[-2:].set(0.0 if grip else env.hand.finger_open)
    return state.replace(data=data.replace(qpos=qpos, ctrl=ctrl))


def _at(state, stage: int):
    return state.replace(info=state.info.replace(stage=jnp.int32(stage)))


def test_stage_advances_only_when_its_test_holds_and_never_falls_back(move_near):
    env, state, _, advance, _ = move_near
    start = state.info.start[CUBE]
    lifted = start + jnp.array([0.0, 0.0, 0.09])
    held_high = _placed(env, state, lifted, grip=True)
    assert int(advance(held_high.data, held_high.info)) == 1       # lifted and held
    loose = _placed(env, state, lifted, grip=False)
    assert int(advance(loose.data, loose.info)) == 0               # not held
    low = _placed(env, state, start + jnp.array([0.0, 0.0, 0.04]), grip=True)
    assert int(advance(low.data, low.info)) == 0                   # held, not high enough
    # At the carry stage, a state that fails every test keeps the index (no fall back) ...
    dropped = _at(_placed(env, state, start, grip=False), 1)
    assert int(advance(dropped.data, dropped.info)) == 1
    # ... and the carry is done once the held cube is within 9 cm of the can.
    can = state.info.start[CAN]
    near = _at(_placed(env, state, can + jnp.array([-0.08, 0.0, 0.09]), grip=True), 1)
    assert int(advance(near.data, near.info)) == 2


@pytest.mark.parametrize("where, succeeds", [
    ("inside", True), ("on_the_can", False), ("outside", False), ("still_held", False)])
def test_place_success_on_hand_placed_states(move_near, where, succeeds):
    env, state, _, _, success = move_near
    can = state.info.start[CAN]
    pos = {"inside": can + jnp.array([-0.1, 0.0, 0.0]),
           "on_the_can": can + jnp.array([-0.1, 0.0, 0.03]),  # set down on something, 3 cm up
           "outside": can + jnp.array([-0.15, 0.0, 0.0]),
           "still_held": can + jnp.array([-0.1, 0.0, 0.0])}[where]
    placed = _at(_placed(env, state, pos, grip=where == "still_held",
                         at_grasp=where == "still_held"), env.num_stages)
    assert bool(success(placed.data, placed.info)) == succeeds
    # The same state before the last stage is done is no success.
    before = _at(placed, env.num_stages - 1)
    assert not bool(success(before.data, before.info))


def test_the_observation_holds_the_experts_turn_to_its_grasp(move_near):
    """A free object's yaw varies per instance, so the rotation the expert commands toward
    the grasp must be readable from the state (else the SFT student cannot imitate it)."""
    env, state, _, _, _ = move_near
    turn = jax.jit(env.observe)(state)["privileged"][-3:]
    action = jax.jit(demos.scripted_expert(env).act)(state)
    assert float(jnp.linalg.norm(turn)) > 0.02  # the instance's grasp is turned from the TCP
    expected = jnp.clip(turn / env.config.max_delta_rot, -1.0, 1.0)
    np.testing.assert_allclose(action[3:6], expected, atol=1e-5)


def test_staged_r_ac_never_drops_as_a_stage_is_done():
    reward = StagedReward(num_stages=3, config=RewardConfig())
    grasps = Grasps(pos=jnp.zeros((2, 3)), quat=jnp.tile(jnp.array([1.0, 0.0, 0.0, 0.0]), (2, 1)))
    episode = EpisodeContext(potential=jnp.float32(0.0), succeeded=jnp.bool_(False),
                             final=jnp.bool_(False))
    tcp = jnp.array([0.3, 0.0, 0.0]), jnp.array([1.0, 0.0, 0.0, 0.0])
    r_ac = lambda stage, progress: float(reward(
        jnp.int32(stage), jnp.float32(progress), *tcp, grasps, jnp.bool_(False),
        episode)["r_ac"])
    for k in range(3):
        assert r_ac(k, 1.0) > r_ac(k, 0.5) > r_ac(k, 0.0)
        # done with stage k (its φ at most 1) scores at least its best
        assert r_ac(k + 1, 0.0) >= r_ac(k, 1.0) - 1e-6
    np.testing.assert_allclose(float(staged_phi(jnp.int32(3), jnp.float32(0.2), 3)), 1.0)
    np.testing.assert_allclose(float(staged_phi(jnp.int32(1), jnp.float32(0.5), 2)), 0.75)


def test_untouched_objects_stay_at_rest_over_an_episode(move_near):
    env, _, view, _, _ = move_near
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
    state = reset(jax.random.split(jax.random.PRNGKey(1), 2))
    still = jnp.zeros((2, env.action_size)).at[:, 6].set(-1.0)
    for _ in range(env.config.episode_steps - 1):
        state = step(state, still)
    pos = jax.vmap(view)(state.data, state.info).pos
    drift = np.abs(np.asarray(pos - state.info.start)).max()
    assert drift < 1e-3, drift
    assert np.allclose(np.asarray(pos[..., 2]), TABLE["top"], atol=1e-3)
    assert not bool(jnp.any(state.done))



def test_distractors_are_static_and_collide_with_nothing():
    """Only the pairs a stage uses collide: the green cube with the hand and the table; the
    distractors, which no stage reads, are static bodies at their sampled poses."""
    task = tasks.STAGED_TASKS["pick_green_among_distractors"]
    assert task.passive == (1, 2, 3, 4)
    m = mjcf.build_free(task.objects, roles=task.roles).mj_model
    assert m.njnt == len(mjcf.build_free((task.objects[0],)).mj_model.jnt_type)  # hand + green
    for other in ("table", "floor", "blue_cube_box", "green_cube_box", "finger_left", "palm"):
        assert not mjcf.collides(m, "red_cube_box", other), other
    for other in ("table", "finger_left", "finger_right"):
        assert mjcf.collides(m, "green_cube_box", other), other
    move_near = tasks.STAGED_TASKS["move_near"]                # stage objects meet each other
    m = mjcf.build_free(move_near.objects, roles=move_near.roles).mj_model
    assert move_near.passive == () and mjcf.collides(m, "cube_box", "can_body")


def test_the_large_bowl_is_a_static_support_the_small_one_rests_on():
    """stack_bowls' large bowl is static: the small bowl collides with it, the hand does not."""
    task = tasks.STAGED_TASKS["stack_bowls"]
    assert task.roles == ("graspable", "support") and task.passive == ()
    m = mjcf.build_free(task.objects, roles=task.roles).mj_model
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "large_bowl_joint") == -1
    for other in ("large_bowl_base", "large_bowl_wall_near", "table", "finger_left"):
        assert mjcf.collides(m, "bowl_base", other), other
    # only the small bowl's base meets the support: 5 box pairs, not 25
    assert not mjcf.collides(m, "bowl_wall_far", "large_bowl_base")
    assert mjcf.collides(m, "bowl_wall_far", "table")
    for hand in ("finger_left", "finger_right", "palm"):
        assert not mjcf.collides(m, "large_bowl_base", hand), hand
    with pytest.raises(ValueError, match="roles"):
        mjcf.free_objects_template(task.objects, ("graspable", "glued"))


@pytest.mark.parametrize("where, succeeds", [
    ("in_the_large_bowl", True), ("off_centre", False), ("on_its_wall", False),
    ("beside_it", False)])
def test_stacking_succeeds_on_the_large_bowls_base_only(where, succeeds):
    env = tasks.make("stack_bowls")
    state = jax.jit(env.reset)(jax.random.PRNGKey(1))
    large = state.info.start[1]
    seat = float(jax.jit(env.view)(state.data, state.info).seat[1])
    assert seat == pytest.approx(float(state.info.params[1]["size"]["wall"]))
    pos = {"in_the_large_bowl": large + jnp.array([0.01, 0.0, seat]),
           "off_centre": large + jnp.array([0.02, 0.0, seat]),  # its walls would meet
           "on_its_wall": large + jnp.array([0.0, 0.0, 0.04]),
           "beside_it": large + jnp.array([-0.13, 0.0, 0.0])}[where]
    placed = _at(_placed(env, state, pos, grip=False, at_grasp=False), env.num_stages)
    assert bool(jax.jit(env.success)(placed.data, placed.info)) == succeeds
    place = env.task.stages[-1]
    view = jax.jit(env.view)(placed.data, placed.info)
    # the descent aims at the large bowl's seat, at its centre
    np.testing.assert_allclose(place.goal(view), large + jnp.array([0.0, 0.0, seat]),
                               atol=1e-6)
    np.testing.assert_allclose(place.direction(view) @ (place.goal(view) - view.pos[0]),
                               jnp.linalg.norm(place.goal(view) - view.pos[0]), rtol=1e-5)


@pytest.mark.parametrize("where, succeeds", [
    ("in_the_pot", True), ("on_its_rim", False), ("above_it", False), ("beside_it", False)])
def test_the_cube_placed_succeeds_on_the_pots_base_only(where, succeeds):
    env = tasks.make("cube_to_pot")
    state = jax.jit(env.reset)(jax.random.PRNGKey(1))
    pot, size = state.info.start[1], state.info.params[1]["size"]
    seat = float(size["wall"])
    rim = float(size["half_width"]) - 0.5 * seat
    pos = {"in_the_pot": pot + jnp.array([0.03, -0.02, seat]),
           "on_its_rim": pot + jnp.array([-rim, 0.0, float(size["height"])]),
           "above_it": pot + jnp.array([0.0, 0.0, seat + 0.05]),
           "beside_it": pot + jnp.array([-0.2, 0.0, 0.0])}[where]
    placed = _at(_placed(env, state, pos, grip=False, at_grasp=False), env.num_stages)
    assert bool(jax.jit(env.success)(placed.data, placed.info)) == succeeds


def test_distractors_start_apart_and_behind_the_green_cube():
    """At every reset the cubes' footprints (half diagonals, any yaw) do not overlap, and
    every distractor stands behind the green cube, clear of the hand's approach along +x."""
    task = tasks.STAGED_TASKS["pick_green_among_distractors"]
    for key in jax.random.split(jax.random.PRNGKey(3), 64):
        params = [o.sample(k, task.ranges(o)) for o, k in zip(
            task.objects, jax.random.split(key, len(task.objects)), strict=True)]
        xy = np.array([[float(p["pose"]["x"]), float(p["pose"]["y"])] for p in params])
        reach = np.array([float(p["size"]["edge"]) for p in params]) / np.sqrt(2.0)
        for i in range(len(xy)):
            for j in range(i + 1, len(xy)):
                assert np.linalg.norm(xy[i] - xy[j]) > reach[i] + reach[j]
        assert np.all(xy[1:, 0] - reach[1:] > xy[0, 0] + reach[0] + 0.03)


def test_the_camera_labels_the_active_stages_object_as_the_part():
    """move_near's cube (every stage's object) is the part, the can the carcass, the table the
    floor; the images come with the reset and with every step."""
    from sage_jax.observation import CARCASS, FLOOR, PART

    env = tasks.make("move_near", camera=True, camera_width=24, camera_height=24)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert state.obs["depth"].shape == state.obs["seg"].shape == (24, 24)
    seg = np.asarray(state.obs["seg"])
    assert {PART, CARCASS, FLOOR} <= set(np.unique(seg).tolist())
    cube = np.argwhere(seg == PART).mean(0)     # the cube stands in front of the can: lower
    can = np.argwhere(seg == CARCASS).mean(0)   # in the image than the can's pixels' middle
    assert cube[0] > can[0]
    step = jax.jit(env.step)(state, jnp.zeros(env.action_size))
    assert np.array_equal(np.unique(np.asarray(step.obs["seg"])), np.unique(seg))


def test_staged_task_settings_are_checked():
    with pytest.raises(tasks.TaskError, match="articulated parts only"):
        tasks.make("pick_can", tracking=True)
    with pytest.raises(tasks.TaskError, match="solver"):
        tasks.make("pick_can", solver=3)


@pytest.mark.heavy
@pytest.mark.parametrize("name", sorted(tasks.STAGED_TASKS))
def test_the_staged_expert_solves_every_staged_task(name):
    env = tasks.make(name)
    state, metrics = demos.run_expert(env, jax.random.split(jax.random.PRNGKey(5), 64))
    assert float(jnp.mean(metrics["success"][-1])) >= 0.9
    static = [i for i, role in enumerate(env.task.roles) if role != "graspable"]
    if static:  # static objects stand where each instance's fields put them
        ids = jnp.array([mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_BODY, o.name)
                         for o in env.task.objects])
        xpos = jax.jit(jax.vmap(lambda s: mjx.kinematics(
            s.info.fields.apply(env.mjx_model), s.data).xpos[ids]))(state)
        view = jax.jit(jax.vmap(env.view))(state.data, state.info)
        np.testing.assert_allclose(xpos[:, static], view.pos[:, static], atol=1e-6)
        np.testing.assert_allclose(view.pos[:, static], state.info.start[:, static])


@pytest.mark.heavy
def test_a_free_object_scene_steps_at_b256_on_the_cpu(tmp_path):
    """Importing sage_jax turns off XLA's concurrency-optimised CPU scheduler, which deadlocks
    a step of the free-object scene at this batch (it never returned in 150 s)."""
    script = tmp_path / "step.py"
    script.write_text(
        "import jax, jax.numpy as jnp\n"
        "from sage_jax import tasks\n"
        "env = tasks.make('pick_can')\n"
        "s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 256))\n"
        "s = jax.jit(jax.vmap(env.step))(s, jnp.zeros((256, 7)))\n"
        "print(float(s.reward.sum()))\n")
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JAX_PLATFORMS"] = "cpu"
    out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True,
                         text=True, timeout=400, cwd=pathlib.Path(__file__).parents[2])
    assert out.returncode == 0, out.stderr[-2000:]
