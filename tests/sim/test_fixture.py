"""Staged tasks with an articulated fixture (`drawer_place`, `stapler_to_drawer`,
`bowl_to_microwave`): what collides with what, the object's start on the cabinet (and, heavy,
its rest untouched), the Articulate stage and the receptacle on hand-set drawer positions, the
microwave's mouth and receptacle, the place tests inside the drawer and the microwave, and the
task's own episode length."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from sage_jax import tasks
from sage_jax.concepts import transforms as tf
from sage_jax.concepts.free_objects import FREE_OBJECTS
from sage_jax.sim import mjcf
from sage_jax.sim.env import EnvConfig
from sage_jax.sim.staged import StagedTask
from sage_jax.sim.stages import FIXTURE, MOUTH, Articulate, Lift

CUBE = 0



@pytest.fixture(scope="module")
def drawer_place():
    """drawer_place's env, one reset instance, and jitted view / success."""
    env = tasks.make("drawer_place")
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    return env, state, jax.jit(env.view), jax.jit(env.success)


def _with(env, state, q: float, cube_pos=None, stage: int = 0):
    """The state with the drawer's joint at q, the cube's free joint at `cube_pos` [3]
    (upright; None: where it is), the hand 30 cm above everything with open fingers, and
    the stage index `stage`."""
    qpos = state.data.qpos.at[int(env._fixture_qadr[env.task.fixture.part])].set(q)
    if cube_pos is not None:
        adr = int(env._object_qadr[CUBE])
        qpos = qpos.at[adr:adr + 3].set(jnp.asarray(cube_pos))
    qpos = qpos.at[env.hand.qadr[2]].set(0.3).at[env.hand.finger_qadr].set(env.hand.finger_open)
    data = state.data.replace(qpos=qpos, ctrl=state.data.ctrl.at[-2:].set(env.hand.finger_open))
    return state.replace(data=data, info=state.info.replace(stage=jnp.int32(stage)))


def test_the_cube_meets_the_cabinets_top_and_the_drawer_and_the_hand_passes_the_carcass():
    task = tasks.STAGED_TASKS["drawer_place"]
    m = tasks.make("drawer_place").mj_model
    with pytest.raises(mjcf.MJCFError, match=r"lacks .*\['table'\]"):  # no table here
        mjcf.collides(m, "cube_box", "table")
    for support in ("carcass_top", "part_bottom", "part_left", "part_right", "part_back",
                    "part_front", "floor", "finger_left"):
        assert mjcf.collides(m, "cube_box", support), support
    for other in ("carcass_left", "carcass_bottom", "handle_bar"):
        assert not mjcf.collides(m, "cube_box", other), other
    assert not mjcf.collides(m, "part_bottom", "carcass_bottom")  # the drawer slides freely
    assert not mjcf.collides(m, "finger_left", "carcass_top")
    assert mjcf.collides(m, "finger_left", "handle_bar")
    with pytest.raises(mjcf.MJCFError, match=r"support geoms \['carcass_lid'\]"):
        mjcf.build_free(task.objects, roles=task.roles, fixture=task.fixture.blueprint,
                        fixture_supports=("carcass_lid",))


def test_the_cube_starts_on_the_cabinets_top(drawer_place):
    """At every reset the cube stands on the carcass's top, behind its front edge and within
    its width."""
    env, _, _, _ = drawer_place
    for key in jax.random.split(jax.random.PRNGKey(2), 8):
        state = jax.jit(env.reset)(key)
        p = state.info.fixture_params
        frame = env.task.fixture.blueprint.object_pose(p)
        cube = state.info.start[CUBE]
        assert float(cube[2]) == pytest.approx(float(frame.pos[2] + p["carcass"]["height"]),
                                               abs=1e-5)
        local = tf.quat_rotate(tf.quat_conj(frame.quat), cube - frame.pos)
        half_edge = 0.5 * float(state.info.params[CUBE]["size"]["edge"])
        assert float(local[0]) - half_edge > 0.0
        assert abs(float(local[1])) + half_edge < 0.5 * float(p["carcass"]["width"])


def test_the_articulate_stage_reads_the_drawer_and_its_receptacle_moves_with_it(drawer_place):
    env, state, view, _ = drawer_place
    articulate = env.task.stages[0]
    assert isinstance(articulate, Articulate)
    lo, hi = (float(x) for x in state.info.fixture_ps.joint_range)
    closed = view(_with(env, state, lo).data, state.info)
    half = view(_with(env, state, lo + 0.5 * (hi - lo)).data, state.info)
    opened = view(_with(env, state, lo + 0.75 * (hi - lo)).data, state.info)
    assert float(half.fixture.fraction) == pytest.approx(0.5, abs=1e-5)
    assert float(articulate.progress(half)) == pytest.approx(0.5 / 0.7, abs=1e-5)
    assert not bool(articulate.done(half)) and bool(articulate.done(opened))
    axis = state.info.fixture_ps.axis_dir
    np.testing.assert_allclose(half.fixture.v_star, axis, atol=1e-6)  # a slide: its axis
    # the handle's grasps slide out with the drawer, the receptacle by half as much
    dq = 0.5 * (hi - lo)
    np.testing.assert_allclose(half.fixture.grasps.pos - closed.fixture.grasps.pos,
                               jnp.broadcast_to(dq * axis, closed.fixture.grasps.pos.shape),
                               atol=1e-5)
    np.testing.assert_allclose(half.pos[FIXTURE] - closed.pos[FIXTURE], 0.5 * dq * axis,
                               atol=1e-5)
    # at the start the receptacle is where it will be once the stage is done
    at_goal = view(_with(env, state, lo + 0.7 * (hi - lo)).data, state.info)
    np.testing.assert_allclose(state.info.start[FIXTURE], at_goal.pos[FIXTURE], atol=1e-5)


@pytest.mark.parametrize("where, succeeds", [
    ("in_the_drawer", True), ("on_the_cabinet", False), ("above_the_drawer", False),
    ("on_the_floor", False)])
def test_the_cube_placed_succeeds_on_the_drawers_floor_only(drawer_place, where, succeeds):
    env, state, view, success = drawer_place
    lo, hi = (float(x) for x in state.info.fixture_ps.joint_range)
    q = lo + 0.75 * (hi - lo)
    receptacle = view(_with(env, state, q).data, state.info).pos[FIXTURE]
    pos = {"in_the_drawer": receptacle + jnp.array([0.01, 0.01, 0.0]),
           "on_the_cabinet": state.info.start[CUBE],
           "above_the_drawer": receptacle + jnp.array([0.0, 0.0, 0.08]),
           "on_the_floor": receptacle.at[2].set(0.0) - jnp.array([0.25, 0.0, 0.0])}[where]
    placed = _with(env, state, q, pos, stage=env.num_stages)
    assert bool(success(placed.data, placed.info)) == succeeds


def test_a_staged_task_sets_its_episode_length_unless_the_config_does():
    assert tasks.make("drawer_place").config.episode_steps == 150
    assert tasks.make("drawer_place", episode_steps=120).config.episode_steps == 120
    assert tasks.make("pick_can").config.episode_steps == 100
    assert tasks.make("drawer").config.episode_steps == 100
    with pytest.raises(ValueError, match="episode_steps must be >= 1 or null"):
        EnvConfig(episode_steps=0)


def test_a_task_reading_a_fixture_needs_one_and_its_articulate_stage():
    cube = FREE_OBJECTS["cube"]
    with pytest.raises(ValueError, match="has none"):
        StagedTask("t", (cube,), (Articulate(), Lift(0)), "open it")
    fixture = tasks.STAGED_TASKS["drawer_place"].fixture
    with pytest.raises(ValueError, match="no Articulate stage"):
        StagedTask("t", (cube,), (Lift(0),), "lift it", fixture=fixture)
    with pytest.raises(ValueError, match="on_fixture"):
        StagedTask("t", (cube, cube), (Articulate(), Lift(0)), "lift it", fixture=fixture,
                   on_fixture=(1,))


@pytest.mark.parametrize("name", ["drawer_place", "stapler_to_drawer"])
def test_the_receptacle_lies_on_the_opened_drawers_floor_in_the_simulator(name):
    """The receptacle is on the top face of the target drawer's floor geom as MuJoCo places
    it (its instance's fields, the drawer at its stage's goal), outside the carcass's front."""
    env = tasks.make(name)
    state = jax.jit(env.reset)(jax.random.PRNGKey(4))
    fixture, articulate = env.task.fixture, env.task.stages[0]
    lo, hi = (float(x) for x in state.info.fixture_ps.joint_range)
    opened = _with(env, state, lo + articulate.fraction * (hi - lo))
    floor_name = fixture.supports[1]
    assert floor_name == f"{fixture.blueprint.part_names[fixture.part]}_bottom"
    floor = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_GEOM, floor_name)
    model = opened.info.fields.apply(env.mjx_model)
    data = jax.jit(mjx.kinematics)(model, opened.data)
    receptacle = jax.jit(env.view)(opened.data, opened.info).pos[FIXTURE]
    local = tf.quat_rotate(tf.quat_conj(tf.mat_to_quat(data.geom_xmat[floor])),
                           receptacle - data.geom_xpos[floor])
    size = model.geom_size[floor]
    assert float(local[2]) == pytest.approx(float(size[2]), abs=1e-5)
    assert np.all(np.abs(np.asarray(local[:2])) < np.asarray(size[:2]))
    frame = fixture.blueprint.object_pose(opened.info.fixture_params)
    assert float(tf.quat_rotate(tf.quat_conj(frame.quat), receptacle - frame.pos)[0]) < 0.0


@pytest.fixture(scope="module")
def bowl_to_microwave():
    """bowl_to_microwave's env, one reset instance, and jitted view / success."""
    env = tasks.make("bowl_to_microwave")
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    return env, state, jax.jit(env.view), jax.jit(env.success)


def test_the_microwave_stands_on_the_table_and_the_bowl_meets_its_floor_and_walls():
    m = tasks.make("bowl_to_microwave").mj_model
    for support in ("table", "carcass_bottom", "carcass_left", "carcass_back"):
        assert mjcf.collides(m, "bowl_base", support), support
    assert not mjcf.collides(m, "bowl_wall_far", "carcass_bottom")  # its base alone
    for other in ("carcass_top", "part_panel"):
        assert not mjcf.collides(m, "bowl_base", other), other
    assert mjcf.collides(m, "finger_left", "part_panel")
    assert not mjcf.collides(m, "finger_left", "carcass_top")


def test_the_microwaves_mouth_is_in_front_of_its_opening_and_the_receptacle_on_its_floor(
        bowl_to_microwave):
    """In the microwave's frame the mouth is `mouth_distance` in front of the opening's
    centre and the receptacle midway in, both at the floor's height; the floor is the top
    face of the carcass's bottom as MuJoCo places it; neither moves with the door, so the
    episode's start rows are the view's."""
    env, state, view, _ = bowl_to_microwave
    fixture, p = env.task.fixture, state.info.fixture_params
    c = p["carcass"]
    frame = fixture.blueprint.object_pose(p)
    local = lambda x: tf.quat_rotate(tf.quat_conj(frame.quat), x - frame.pos)
    v = view(state.data, state.info)
    np.testing.assert_allclose(local(v.pos[MOUTH]), [-fixture.mouth_distance,
                                                     0.5 * c["panel"], c["wall"]], atol=1e-5)
    np.testing.assert_allclose(local(v.pos[FIXTURE]), [0.5 * c["depth"], 0.5 * c["panel"],
                                                       c["wall"]], atol=1e-5)
    np.testing.assert_allclose(state.info.start[-2:], v.pos[-2:], atol=1e-5)
    floor = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "carcass_bottom")
    model = state.info.fields.apply(env.mjx_model)
    data = jax.jit(mjx.kinematics)(model, state.data)
    top = float(data.geom_xpos[floor, 2] + model.geom_size[floor, 2])
    assert float(v.pos[FIXTURE, 2]) == pytest.approx(top, abs=1e-5)


@pytest.mark.parametrize("where, succeeds", [
    ("inside", True), ("at_the_mouth", False), ("on_the_microwave", False),
    ("above_the_floor", False)])
def test_the_bowl_placed_succeeds_on_the_microwaves_floor_only(bowl_to_microwave, where,
                                                               succeeds):
    env, state, view, success = bowl_to_microwave
    lo, hi = (float(x) for x in state.info.fixture_ps.joint_range)
    q = lo + 0.9 * (hi - lo)
    v = view(state.data, state.info)
    receptacle, mouth = v.pos[FIXTURE], v.pos[MOUTH]
    p = state.info.fixture_params
    top = env.task.fixture.blueprint.object_pose(p).pos[2] + p["carcass"]["height"]
    pos = {"inside": receptacle + jnp.array([0.01, 0.01, 0.0]),
           "at_the_mouth": mouth.at[2].set(state.info.start[CUBE, 2]),
           "on_the_microwave": receptacle.at[2].set(top),
           "above_the_floor": receptacle + jnp.array([0.0, 0.0, 0.03])}[where]
    placed = _with(env, state, q, pos, stage=env.num_stages)
    assert bool(success(placed.data, placed.info)) == succeeds


@pytest.mark.heavy
@pytest.mark.parametrize("name", ["drawer_place", "stapler_to_drawer", "bowl_to_microwave"])
def test_the_object_rests_and_the_part_stays_shut_untouched(name):
    """With the hand still, over an episode the object stays where it started (on the
    cabinet's top, a support geom, or on the table) and the fixture's part does not move."""
    env = tasks.make(name)
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
    state = reset(jax.random.split(jax.random.PRNGKey(1), 2))
    still = jnp.zeros((2, env.action_size)).at[:, 6].set(-1.0)
    for _ in range(env.config.episode_steps - 1):
        state = step(state, still)
    view = jax.vmap(env.view)(state.data, state.info)
    drift = np.abs(np.asarray(view.pos[:, CUBE] - state.info.start[:, CUBE])).max()
    assert drift < 1e-3, drift
    np.testing.assert_allclose(view.fixture.fraction, 0.0, atol=1e-3)
    assert not bool(jnp.any(state.done))
