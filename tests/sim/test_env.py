"""Registry smoke tests: every task jits under vmap, has the right shapes, no NaN, isolated
blow-ups, distinct objects per key, deterministic trajectories, clear errors."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

from sage_jax import tasks
from sage_jax.concepts.blueprints import ParameterError
from sage_jax.guidance.rewards import RewardConfig
from sage_jax.sim.env import EnvConfig
from sage_jax.sim.hand import Hand
from tests.sim.rollouts import trajectory

# Every task but those that only narrow another's ranges (the per-part cabinets; tested below).
TASKS = [n for n in tasks.names() if not (n in tasks.TASKS and tasks.TASKS[n].params)]
# The fast tier compiles the env of a slide and a hinge (and, below, the many-part object's);
# the other categories' envs (a compile each) run in the heavy tier.
FAST_TASKS = ("drawer", "door")
EVERY_TASK = [n if n in FAST_TASKS else pytest.param(n, marks=pytest.mark.heavy) for n in TASKS]


def _finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(tree)
               if jnp.issubdtype(x.dtype, jnp.floating))


def test_registry_lists_the_foundation_tasks():
    assert {"drawer", "drawer_close", "door"} <= set(TASKS)


@pytest.mark.parametrize("name", EVERY_TASK)
def test_reset_and_step_under_vmap(env_fns, name):
    batch = 4
    env, reset, step = env_fns(name)
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    state = reset(keys)
    actions = jax.random.uniform(jax.random.PRNGKey(1), (batch, env.action_size), minval=-1,
                                 maxval=1)
    for _ in range(3):
        state = step(state, actions)
    sizes = env.observation_size
    staged = {"stage"} if name in tasks.STAGED_TASKS else set()
    assert set(sizes) == {"proprio", "privileged", "instruction", *staged}
    for k, shape in sizes.items():
        assert state.obs[k].shape == (batch, *shape)
    assert state.reward.shape == (batch,) and state.done.shape == (batch,)
    assert state.truncated.dtype == jnp.bool_
    assert all(v.shape == (batch,) for v in state.metrics.values())
    assert _finite(state.obs) and _finite(state.reward) and _finite(state.data.qpos)
    assert not bool(jnp.any(state.done))
    r = state.metrics
    for term in ("phi_prog", "phi_afford", "success"):
        assert bool(jnp.all((r[term] >= 0) & (r[term] <= 1)))


@pytest.mark.parametrize("name", EVERY_TASK)
def test_blowup_resets_only_that_env(env_fns, name):
    _blowup_resets_only_that_env(env_fns, name)  # the registry test's compiled env


def test_a_blowup_in_the_c_engine_resets_only_that_env(env_fns):
    _blowup_resets_only_that_env(env_fns, "drawer", impl="cpp")


def _blowup_resets_only_that_env(env_fns, name: str, **overrides) -> None:
    """A NaN velocity in env 1 of 4: that env alone is counted, truncated, scored 0 and reset
    with a new object; the others step as they would have."""
    env, reset, step = env_fns(name, **overrides)
    state = reset(jax.random.split(jax.random.PRNGKey(2), 4))
    actions = jnp.zeros((4, env.action_size))
    clean = step(state, actions)
    poisoned = state.replace(data=state.data.replace(qvel=state.data.qvel.at[1].set(jnp.nan)))
    out = step(poisoned, actions)
    np.testing.assert_array_equal(out.metrics["blowup"], [0, 1, 0, 0])
    assert bool(out.done[1]) and bool(out.truncated[1])
    assert float(out.reward[1]) == 0.0
    assert int(out.info.step[1]) == 0  # a new episode began
    assert _finite(out.obs) and _finite(out.data.qpos) and _finite(out.data.qvel)
    for i in (0, 2, 3):
        pick = lambda t, i=i: jax.tree.map(lambda x: x[i], t)
        for a, b in zip(jax.tree.leaves(pick(out.data)), jax.tree.leaves(pick(clean.data)),
                        strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(out.reward[i], clean.reward[i])
    # The reset env got a different object (a real autoreset, not the cached first state).
    old, new = (np.asarray(jax.tree.leaves(s.info.params))[:, 1] for s in (state, out))
    assert not np.allclose(old, new)


@pytest.mark.parametrize("name", EVERY_TASK)
def test_keys_give_distinct_objects_and_same_key_same_trajectory(env_fns, name):
    env, reset, step = env_fns(name)
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    actions = jax.random.uniform(jax.random.PRNGKey(4), (4, env.action_size), minval=-1,
                                 maxval=1)

    s1, q1 = trajectory(reset, step, keys, actions)
    s2, q2 = trajectory(reset, step, keys, actions)
    np.testing.assert_array_equal(q1, q2)
    sizes = np.asarray(s1.info.fields.geom_size)
    assert len({sizes[i].tobytes() for i in range(4)}) == 4
    origins = np.asarray(s1.info.start if name in tasks.STAGED_TASKS
                         else s1.info.p_s.axis_origin)  # where the objects stand / hinge
    assert len({np.round(o, 6).tobytes() for o in origins}) == 4


def test_episode_truncates_at_its_length(env_fns):
    env, reset, step = env_fns("drawer")  # the registry test's compiled env, B = 4
    state = reset(jax.random.split(jax.random.PRNGKey(5), 4))
    first = state.info.params["pose"]["x"]
    flags = []
    for _ in range(env.config.episode_steps):
        state = step(state, jnp.zeros((4, 7)))
        flags.append((bool(state.done[0]), bool(state.truncated[0])))
    assert flags == [(False, False)] * (env.config.episode_steps - 1) + [(True, True)]
    assert int(state.info.step[0]) == 0
    assert not np.allclose(first, state.info.params["pose"]["x"])


def test_unknown_task_names_the_allowed_ones():
    with pytest.raises(tasks.TaskError, match=r"unknown task 'drawr'.*'door'"):
        tasks.make("drawr")


def test_unknown_setting_is_named():
    with pytest.raises(tasks.TaskError, match=r"\['camra'\].*allowed"):
        tasks.make("drawer", camra=True)


def test_out_of_range_parameter_names_key_and_range():
    with pytest.raises(ParameterError, match=r"'carcass.width' = 5.0 is outside .*\[0.35, 0.6\]"):
        tasks.make("drawer", params={"carcass": {"width": 5.0}})
    with pytest.raises(ParameterError, match=r"unknown parameter 'handle.colour'"):
        tasks.make("door", params={"handle": {"colour": 1.0}})


def test_narrowed_range_is_sampled_from(env_fns):
    env = tasks.make("drawer", params={"carcass": {"width": 0.4}})
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(6), 3))
    np.testing.assert_allclose(state.info.params["carcass"]["width"], 0.4, rtol=1e-6)


def test_sparse_reward_is_the_success_indicator(env_fns):
    """r_t = I_success with `mode=sparse` (the drawer's compiled env, its reward swapped), and
    the raw guidance terms are still logged."""
    env, reset, _ = env_fns("drawer")
    sparse = env.with_reward(dataclasses.replace(env.reward, config=RewardConfig(mode="sparse")))
    state = jax.tree.map(lambda x: x[0], reset(jax.random.split(jax.random.PRNGKey(8), 4)))
    span = state.info.p_s.joint_range[1] - state.info.p_s.joint_range[0]
    opened = env.with_part_position(state, state.info.q0 + 0.8 * span)
    terms = jax.jit(sparse.reward_terms)
    for one, succeeded in ((state, 0.0), (opened, 1.0)):
        out = terms(one.data, one.info)
        assert float(out["success"]) == float(out["reward"]) == succeeded
        assert float(out["phi_afford"]) > 0


def test_gripper_action_is_binary():
    env = tasks.make("drawer")
    qpos = jnp.asarray(env._data0.qpos)
    finger = lambda a: np.asarray(env.hand.control(qpos, jnp.zeros(7).at[6].set(a)))[-2:]
    np.testing.assert_allclose(finger(0.2), 0.0)
    np.testing.assert_allclose(finger(1.0), 0.0)
    np.testing.assert_allclose(finger(-0.2), env.hand.finger_open)
    np.testing.assert_allclose(finger(0.0), env.hand.finger_open)


def test_position_gripper_sets_the_opening():
    """`gripper=position`: each finger's target is (1 − g)/2 of its stroke, `command` inverts
    it, and a target below SHUT_FRACTION counts as commanded shut; an unknown gripper is
    refused by name."""
    mj = tasks.make("drawer").mj_model
    hand = Hand(mj, 0.03, 0.15, "position")
    qpos = jnp.zeros(mj.nq)
    finger = lambda g: float(hand.control(qpos, jnp.zeros(7).at[6].set(g))[-1])
    for g, opening in ((-1.0, 1.0), (0.0, 0.5), (0.3, 0.35), (1.0, 0.0)):
        assert finger(g) == pytest.approx(opening * hand.finger_open)
        assert float(hand.command(opening)) == pytest.approx(g)
    shut = lambda g: bool(hand.closing(mjx.make_data(mj).replace(
        ctrl=hand.control(qpos, jnp.zeros(7).at[6].set(g)))))
    assert shut(1.0) and shut(0.6) and not shut(0.4) and not shut(-1.0)
    binary = Hand(mj, 0.03, 0.15)
    assert float(binary.command(0.35)) == -1.0 and float(binary.command(0.1)) == 1.0
    with pytest.raises(ValueError, match="gripper 'parallel' unknown; allowed: binary, position"):
        EnvConfig(gripper="parallel")


def test_observation_holds_the_nearest_grasp_and_the_episode_clock(env_fns):
    env, reset, step = env_fns("door")
    state = reset(jax.random.split(jax.random.PRNGKey(4), 4))
    state = step(state, jnp.zeros((4, env.action_size)))
    for i in range(2):
        one = jax.tree.map(lambda x, i=i: x[i], state)
        g_pos, _ = env.nearest_grasp(one.data, one.info)
        tcp, _ = env.tcp_pose(one.data)
        np.testing.assert_allclose(one.obs["privileged"][:3], g_pos - tcp, atol=1e-6)
        assert float(one.obs["proprio"][-1]) == pytest.approx(1 / env.config.episode_steps)


def test_holding_needs_the_grasp_and_closed_fingers(env_fns):
    env, reset, _ = env_fns("drawer")
    state = jax.tree.map(lambda x: x[0], reset(jax.random.split(jax.random.PRNGKey(6), 4)))
    g_pos, _ = env.nearest_grasp(state.data, state.info)
    at_grasp = state.data.qpos.at[env.hand.qadr[:3]].set(g_pos - env.hand.tcp_home)
    closed = at_grasp.at[env.hand.finger_qadr].set(0.2 * env.hand.finger_open)
    shut = env.hand.control(state.data.qpos, jnp.zeros(7).at[6].set(1.0))

    def holding(qpos, ctrl=shut):
        return bool(env.holding(state.data.replace(qpos=qpos, ctrl=ctrl), state.info))

    assert not holding(state.data.qpos)  # start pose: open and away
    assert not holding(at_grasp)  # at the grasp, fingers open
    assert holding(closed)
    assert not holding(closed, ctrl=state.data.ctrl)  # closed, but commanded open: letting go
    assert not holding(state.data.qpos.at[env.hand.finger_qadr].set(0.0))  # closed, away


def test_storage_furniture_acts_on_the_part_its_instruction_names():
    env = tasks.make("storage_furniture")
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(9), 24))
    target = np.asarray(state.info.target)
    assert set(target.tolist()) == {0, 1, 2}
    np.testing.assert_array_equal(state.obs["instruction"], target)
    joints = np.asarray(state.data.qpos)[:, env._part_qadr]  # [B, 3]
    for i, t in enumerate(target):
        np.testing.assert_allclose(joints[i, t], state.info.q0[i], atol=1e-6)
        assert np.all(np.delete(joints[i], t) == 0.0)  # the other parts start shut
    # Success is the target's: opening another part does not count.
    one = jax.tree.map(lambda x: x[0], state)
    span = float(one.info.p_s.joint_range[1])
    terms = jax.jit(env.reward_terms)
    other = env._part_qadr[(int(target[0]) + 1) % 3]
    moved = lambda adr, q: one.data.replace(qpos=one.data.qpos.at[adr].set(q))
    assert float(terms(moved(env._part_qadr[target[0]], 0.8 * span), one.info)["success"]) == 1
    assert float(terms(moved(other, 0.2), one.info)["success"]) == 0
    fixed = tasks.make("storage_furniture", params={"target": {"part": 2}})
    state = jax.jit(jax.vmap(fixed.reset))(jax.random.split(jax.random.PRNGKey(9), 4))
    assert np.all(np.asarray(state.info.target) == 2)
    assert fixed.task.instructions[2] == "open the cabinet door"


def _targets(env, n: int) -> np.ndarray:
    """The target part [n] of n new episodes (keys 0..n-1 split from one seed)."""
    info, _, _ = jax.jit(jax.vmap(env._new_episode))(jax.random.split(jax.random.PRNGKey(5), n))
    return np.asarray(info.target)


def test_part_weights_set_each_parts_share_of_episodes():
    even = _targets(tasks.make("storage_furniture"), 3000)
    # Equal weights map each uniform draw to the part it drew before.
    np.testing.assert_array_equal(_targets(tasks.make("storage_furniture",
                                                      part_weights=(2.0, 2.0, 2.0)), 3000), even)
    weighted = _targets(tasks.make("storage_furniture", part_weights=(1.0, 1.0, 4.0)), 3000)
    np.testing.assert_allclose(np.bincount(weighted, minlength=3) / 3000, [1 / 6, 1 / 6, 2 / 3],
                               atol=0.03)  # 4 binomial sd at n = 3000
    assert np.all(_targets(tasks.make("storage_furniture", part_weights=(0, 0, 1)), 64) == 2)


@pytest.mark.parametrize("name, weights, match", [
    ("storage_furniture", (1.0, 1.0), "gives 2 weights for task 'storage_furniture's 3 parts"),
    ("storage_furniture_door", (1.0, 1.0, 1.0), "does not draw its target from several parts"),
    ("drawer", (1.0,), "acts on one part"),
    ("stapler_to_drawer", (1.0,), "staged task 'stapler_to_drawer' has no part to draw"),
])
def test_part_weights_the_task_cannot_use_are_refused_by_name(name, weights, match):
    with pytest.raises(ValueError, match=f"env.part_weights.*{match}"):
        tasks.make(name, part_weights=weights)
    with pytest.raises(ValueError, match="part_weights must be non-negative"):
        EnvConfig(part_weights=(1.0, -1.0, 1.0))


@pytest.mark.parametrize("part", [0, 1, 2])
def test_a_per_part_cabinet_task_acts_on_its_part_only(part):
    name = f"storage_furniture_{('upper_drawer', 'lower_drawer', 'door')[part]}"
    env = tasks.make(name, params={"carcass": {"width": 0.5}})
    keys = jax.random.split(jax.random.PRNGKey(3), 16)
    state = jax.vmap(env.reset)(keys)
    assert np.all(np.asarray(state.info.target) == part)
    np.testing.assert_allclose(state.info.params["carcass"]["width"], 0.5)  # params still apply
    with pytest.raises(tasks.TaskError, match=f"'{name}' fixes target.part"):
        tasks.make(name, params={"target": {"part": 0}})


def _press_onto_carcass_top(contacts: str, impl: str = "jax", params=None) -> float:
    """Height [m] of the TCP over the carcass top's upper face after steering the hand 15 cm
    above its centre, then 5 cm below its upper face."""
    import mujoco

    env = tasks.make("drawer", contacts=contacts, start_jitter=0.0, impl=impl, params=params)
    top = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "carcass_top")

    def upper_face(state):
        return state.data.geom_xpos[top] + jnp.array([0.0, 0.0, 1.0]) * \
            state.info.fields.geom_size[top, 2]

    @jax.jit
    def run(key):
        state = env.reset(key)

        def steer(state, step):
            still, offset = step
            target = upper_face(state) + jnp.array([0.0, 0.0, 1.0]) * offset
            toward = (target - env.tcp_pose(state.data)[0]) / env.config.max_delta_pos
            action = jnp.where(still, 0.0, jnp.clip(toward, -1, 1))
            return env.step(state, jnp.zeros(7).at[:3].set(action)), None

        # Step 0 stands still (the reset pose's kinematics), so the program holds one step.
        offsets = jnp.concatenate([jnp.zeros(1), jnp.full(25, 0.15), jnp.full(15, -0.05)])
        still = jnp.arange(offsets.shape[0]) == 0
        state, _ = jax.lax.scan(steer, state, (still, offsets))
        return env.tcp_pose(state.data)[0][2] - upper_face(state)[2]

    return float(run(jax.random.PRNGKey(0)))


def test_full_contacts_stop_the_hand_at_the_carcass():
    # minimal contacts: only the fingers against handle and front panel, so the hand sinks
    # through the carcass top; full: it rests on it
    assert _press_onto_carcass_top("minimal") < -0.03
    assert 0.0 < _press_onto_carcass_top("full") < 0.05


@pytest.mark.parametrize("height", [0.16, 0.3])
def test_the_c_engine_stops_the_hand_at_its_own_instance_s_carcass(height):
    """`impl=cpp`: each env steps its own instance, so the hand rests on the top of the
    carcass it was given (the lowest and the highest), not the nominal one's."""
    params = {"carcass": {"height": height}, "pose": {"z": 0.12}}
    assert 0.0 < _press_onto_carcass_top("full", "cpp", params) < 0.05


def test_unknown_contacts_are_named():
    with pytest.raises(ValueError, match="contacts 'all' unknown; allowed: minimal, full"):
        tasks.make("drawer", contacts="all")


def test_part_weights_from_the_command_line_are_a_tuple_of_floats_or_a_named_error():
    from sage_jax.algos import config

    cfg = config.from_mapping({"env": {"part_weights": [1, 1, 4]}})
    assert cfg.env.part_weights == (1.0, 1.0, 4.0)
    with pytest.raises(config.ConfigError, match="'env.part_weights' must be a list of numbers"):
        config.from_mapping({"env": {"part_weights": ["door"]}})
