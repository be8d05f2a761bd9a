"""Free objects: they stand still on the table when untouched, and the gripper picks each one
physically (friction fingers, no weld) with a side grasp from its grasp set."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from sage_jax.concepts import free_objects as fo
from sage_jax.concepts import transforms as tf
from sage_jax.sim import mjcf

HOME = np.array([0.0, 0.0, 0.42])  # the TCP with the hand's slide joints at 0 (gripper.xml)
CONTROL_DT, STEP = 0.05, 0.02      # a waypoint plan moves the TCP ≤ 2 cm per control step
KINDS = sorted(fo.FREE_OBJECTS)


def _model(objects, params, iterations=fo.SOLVER["solver_iterations"]):
    """The scene with `objects` laid out at `params`, compiled for C MuJoCo."""
    return mjcf.free_object_model(tuple(objects), tuple(params), iterations=iterations)


def _free_qadr(mj, obj):
    return mj.jnt_qposadr[mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, f"{obj.name}_joint")]


def pick_plan(obj, p):
    """Control targets [T, nu] of a scripted side grasp: roll the jaws level at home, move above
    and in front of the first grasp of G_set, advance onto it, close, lift 10 cm."""
    rest = obj.rest_pose(p)
    grasp = obj.world_grasps(p, rest.pos, rest.quat)
    at = np.asarray(grasp.pos[0], np.float64)
    approach = np.asarray(tf.quat_rotate(grasp.quat[0], jnp.array([1.0, 0.0, 0.0])))
    pre = at - 0.09 * approach
    waypoints = [(HOME, 0.045, 15), (pre + [0, 0, 0.08], 0.045, 0), (pre, 0.045, 0),
                 (at, 0.045, 5), (at, 0.0, 12), (at + [0, 0, 0.1], 0.0, 10)]
    rows, here = [], HOME
    for target, fingers, hold in waypoints:
        n = max(1, int(np.ceil(np.linalg.norm(target - here) / STEP)))
        for i in [*range(1, n + 1), *[n] * hold]:
            tcp = here + (target - here) * i / n
            rows.append([*(tcp - HOME), float(p["pose"]["yaw"]), 0.0, -np.pi / 2,
                         fingers, fingers])
        here = np.asarray(target, np.float64)
    return np.asarray(rows)


def _lift_c(obj, seed, iterations):
    """The object's rise (m) after the pick plan, stepped by C MuJoCo."""
    p = obj.sample(jax.random.PRNGKey(seed))
    mj = _model([obj], [p], iterations)
    data = mujoco.MjData(mj)
    z = _free_qadr(mj, obj) + 2
    z0 = data.qpos[z]
    for ctrl in pick_plan(obj, p):
        data.ctrl[:] = ctrl
        mujoco.mj_step(mj, data, int(round(CONTROL_DT / mj.opt.timestep)))
    return data.qpos[z] - z0


@pytest.mark.parametrize("kind", KINDS)
def test_the_gripper_picks_each_free_object(kind):
    lifts = [_lift_c(fo.FREE_OBJECTS[kind], seed, fo.SOLVER["solver_iterations"])
             for seed in range(3)]
    assert min(lifts) > 0.08, lifts  # the plan lifts the TCP by 0.10 m


def test_two_solver_iterations_let_a_pinched_box_escape():
    # why free-object scenes use SOLVER: the articulated tasks' 2 iterations lose the cube
    lifts = [_lift_c(fo.FREE_OBJECTS["cube"], seed, 2) for seed in range(3)]
    assert min(lifts) < 0.05, lifts


def test_free_objects_rest_in_mjx():
    objects = [fo.FREE_OBJECTS[k] for k in KINDS]
    params = [o.sample(jax.random.PRNGKey(i)) for i, o in enumerate(objects)]
    for i, p in enumerate(params):  # side by side along y, apart
        p["pose"]["y"] = jnp.float32(-0.24 + 0.16 * i)
    mj = _model(objects, params)
    model = mjx.put_model(mj)
    data = mjx.make_data(model).replace(ctrl=jnp.zeros(mj.nu).at[-2:].set(0.045))
    after = jax.jit(lambda d: jax.lax.fori_loop(0, 500, lambda _, d: mjx.step(model, d), d))(data)
    for obj in objects:
        adr = _free_qadr(mj, obj)
        before, now = np.asarray(data.qpos[adr:adr + 7]), np.asarray(after.qpos[adr:adr + 7])
        assert np.linalg.norm(now[:3] - before[:3]) < 1e-3, obj.name  # 5 s untouched
        turned = float(tf.quat_angle(jnp.asarray(before[3:]), jnp.asarray(now[3:])))
        assert turned < np.radians(0.5), obj.name
        assert before[2] == pytest.approx(fo.TABLE["top"])


def test_grasps_sit_inside_the_object_at_its_grasp_height():
    for obj in fo.FREE_OBJECTS.values():
        p = obj.sample(jax.random.PRNGKey(3))
        grasps = obj.grasps(p)
        half = obj.extent(p)
        assert grasps.pos.shape == (2, 3) and grasps.quat.shape == (2, 4)
        assert np.all(np.abs(np.asarray(grasps.pos[:, :2])) <= np.asarray(half[:2]) + 1e-6)
        assert np.allclose(grasps.pos[:, 2], obj.grasp_height(p))
        assert 2 * half[1] < 0.08, obj.name  # the jaws open to 9 cm
        closing = jax.vmap(lambda q: tf.quat_rotate(q, jnp.array([0.0, 0.0, 1.0])))(grasps.quat)
        assert np.allclose(np.abs(np.asarray(closing)), [0, 1, 0], atol=1e-6)  # across y


@pytest.mark.heavy
@pytest.mark.parametrize("kind", KINDS)
def test_mjx_picks_each_free_object(kind):
    obj = fo.FREE_OBJECTS[kind]
    p = obj.sample(jax.random.PRNGKey(1))
    mj = _model([obj], [p])
    model = mjx.put_model(mj)
    substeps = int(round(CONTROL_DT / mj.opt.timestep))

    def control(data, ctrl):
        data = data.replace(ctrl=ctrl)
        return jax.lax.fori_loop(0, substeps, lambda _, d: mjx.step(model, d), data), None

    data0 = mjx.make_data(model)
    plan = jnp.asarray(pick_plan(obj, p), jnp.float32)
    data, _ = jax.jit(lambda d: jax.lax.scan(control, d, plan))(data0)
    z = _free_qadr(mj, obj) + 2
    assert float(data.qpos[z] - data0.qpos[z]) > 0.08
