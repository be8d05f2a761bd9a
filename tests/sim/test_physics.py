"""The physics engines (`env.impl`): MuJoCo's C engine steps each env's own instance as MJX's
JAX implementation does, rewrites a model only for a new episode, bounds resized geoms, and
unknown engines are named; moving parts clear the fixed geoms they move over (what the C
engine found)."""

import copy
import dataclasses

import jax
import mujoco
import numpy as np
import pytest

from sage_jax import tasks
from sage_jax.algos import demos
from sage_jax.sim import physics


def test_unknown_engine_is_named():
    with pytest.raises(ValueError, match="env.impl 'c' unknown; allowed: auto, jax, cpp"):
        tasks.make("drawer", impl="c")
    with pytest.raises(ValueError, match="'warp' is not available here.*allowed: auto, jax"):
        tasks.make("drawer", impl="warp")


def test_resized_primitives_get_their_own_bounds():
    mj = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom type='box' size='.1 .2 .3'/><geom type='capsule' "
        "size='.05 .2'/><geom type='plane' size='1 1 .1'/></worldbody></mujoco>")
    sizes = np.array([[0.4, 0.5, 0.6], [0.1, 0.3, 0.0], [2.0, 2.0, 0.1]])
    aabb = physics.aabb_of(mj, sizes)
    np.testing.assert_allclose(aabb[0], [0, 0, 0, 0.4, 0.5, 0.6])
    np.testing.assert_allclose(aabb[1], [0, 0, 0, 0.1, 0.1, 0.4])
    np.testing.assert_allclose(aabb[2], mj.geom_aabb[2])  # a plane's bounds are not its size


def _fields(env, keys) -> dict[str, np.ndarray]:
    """The episodes' model fields of reset(keys), {name: [B, ...]} as the host receives them."""
    fields = jax.jit(jax.vmap(env.reset))(keys).info.fields
    return {f.name: np.asarray(getattr(fields, f.name), np.float64)
            for f in dataclasses.fields(fields)}


def test_a_model_is_rewritten_only_for_a_new_episode():
    env = tasks.make("drawer")
    engine = physics.CEngine(env.mj_model, substeps=1, threads=1)
    fields = _fields(env, jax.random.split(jax.random.PRNGKey(0), 2))
    first = engine.models_for(fields)
    np.testing.assert_allclose(first[1].geom_size, fields["geom_size"][1])
    assert not np.allclose(first[0].geom_size, first[1].geom_size)  # two instances
    first[0].geom_size[0] = 9.0  # were env 0 rewritten, this would go
    fields["geom_size"][1] *= 1.5  # env 1 starts a new episode
    second = engine.models_for(fields)
    assert second[0].geom_size[0, 0] == 9.0
    np.testing.assert_allclose(second[1].geom_size, fields["geom_size"][1])
    np.testing.assert_allclose(second[1].geom_aabb,
                               physics.aabb_of(env.mj_model, fields["geom_size"][1]))


def _expert_qpos(impl: str, steps: int = 40) -> np.ndarray:
    """qpos [T, B, nq] of the scripted expert on two drawers with full contacts and a solver
    run to convergence (30 iterations)."""
    env = tasks.make("drawer", contacts="full", impl=impl, solver_iterations=30,
                     ls_iterations=20)
    expert = demos.scripted_expert(env)

    @jax.jit
    def run(keys):
        def body(state, _):
            state = jax.vmap(env.step)(state, jax.vmap(expert.act)(state))
            return state, state.data.qpos

        return jax.lax.scan(body, jax.vmap(env.reset)(keys), None, length=steps)[1]

    return np.asarray(run(jax.random.split(jax.random.PRNGKey(3), 2)))


@pytest.mark.heavy
def test_the_c_engine_steps_the_expert_s_episode_as_mjx_does():
    """Full contacts, the expert reaching, grasping and pulling: with the solver converged the
    C engine's trajectory is MJX-JAX's to float32 rounding, contacts included (the same
    model, collisions and instance per env). At the envs' 2 iterations the two stop the
    solver at different points once in contact (RESULTS.md, the C engine)."""
    jax_q, cpp_q = _expert_qpos("jax"), _expert_qpos("cpp")
    drawer = tasks.make("drawer")._part_qadr[0]
    assert np.all(jax_q[-1, :, drawer] > 0.1)  # the drawers are pulled open
    np.testing.assert_allclose(cpp_q, jax_q, atol=1e-4)


@pytest.mark.parametrize("task, part, fixed", [
    ("window", "part_sash", ("carcass_left", "carcass_right", "carcass_bottom", "carcass_top")),
    ("faucet", "part_hub", ("carcass_column",)),
])
def test_moving_parts_clear_the_geoms_they_move_over(task, part, fixed):
    """Flush, a window's sash lay on the frame's side members and a faucet's hub on its column,
    and the C engine's full contacts held them there (the expert failed 22 % of windows and
    12 % of faucets); every instance now has a gap to each."""
    env = tasks.make(task, contacts="full")
    fields = _fields(env, jax.random.split(jax.random.PRNGKey(5), 8))
    model = copy.deepcopy(env.mj_model)
    data = mujoco.MjData(model)
    gid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
    for i in range(8):
        physics.load_fields(model, {name: value[i] for name, value in fields.items()})
        mujoco.mj_forward(model, data)
        for geom in fixed:
            gap = mujoco.mj_geomDistance(model, data, gid(part), gid(geom), 0.1, None)
            assert gap > 0.001, (i, geom, gap)
