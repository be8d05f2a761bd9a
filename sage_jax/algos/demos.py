"""Scripted expert that executes a concept's manipulation blueprint: approach the nearest grasp
of G_set down a funnel along its approach axis, close the fingers once there, then move along
v*_t recomputed from the current P_k^t every step. The demonstration source for SFT.

The expert is reactive: every decision is a function of the current state (no clock), so a
policy can imitate it from its observation and it recovers when a grasp slips."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax.algos import rollout
from sage_jax.algos.rollout import GuideFn, Policy
from sage_jax.concepts import transforms as tf
from sage_jax.concepts.assets import Grasps
from sage_jax.concepts.blueprints import interaction_direction
from sage_jax.sim.env import ArticulationEnv, State
from sage_jax.sim.staged import StagedEnv, StagedState
from sage_jax.sim.stages import FIXTURE


@dataclasses.dataclass(frozen=True, kw_only=True)
class ReachGains:
    """How an expert reaches a grasp and moves what it holds (`reach_then_move`); distances in
    m, angles in rad, `pull_speed` in m per control step along v*.

    The approach target stands off the grasp by `pregrasp_distance` along its approach axis,
    shrinking to 0 as the lateral error falls below `funnel_radius` and the orientation error
    below `funnel_angle`; the fingers close within `close_radius` of the grasp and stay closed
    while the env says the gripper holds it, which is also when the move runs, the TCP pulled
    toward the grasp by `hold_gain`. The hold is what makes the fingers imitable: without it
    they would open whenever the move drifts the TCP past `close_radius`, a few millimetres
    no camera resolves. Before the grasp the fingers stand `pregrasp_opening` of their stroke
    apart where the gripper sets its opening (`env.gripper=position`), fully open otherwise."""

    pregrasp_distance: float = 0.07
    funnel_radius: float = 0.02
    funnel_angle: float = 0.2
    close_radius: float = 0.012
    pull_speed: float = 0.02
    hold_gain: float = 0.5
    pregrasp_opening: float = 1.0


@dataclasses.dataclass(frozen=True)
class ScriptedExpert(ReachGains):
    """The expert of an articulated part, with `ReachGains`; holding is `env.holding` (within
    its engage distance, fingers shut). The pull eases to a hold over the last
    `ease_fraction` of the joint range toward the goal, so the part rests at its limit in the
    closed fingers instead of being dragged out of them. Round a hinge the pull is slowed so
    that the grasp turns by at most `turn_fraction` of the action's rotation step per control
    step (the wrist keeps up with a short lever)."""

    env: ArticulationEnv
    turn_fraction: float = 0.5
    ease_fraction: float = 0.05
    # 16 mm a finger: past the thickest handle's half (a 12 mm bar radius) with 4 mm for the
    # approach's error; the free objects' staged expert opens fully (ReachGains' 1.0).
    pregrasp_opening: float = dataclasses.field(default=0.35, kw_only=True)

    def act(self, state: State) -> jax.Array:
        """The 7-D action for one env state; [7]."""
        env, info, data = self.env, state.info, state.data
        g_pos, g_quat = env.nearest_grasp(data, info)
        v_star = interaction_direction(info.p_s, g_pos, env.task.goal_sign)
        speed = jnp.where(info.p_s.revolute,
                          jnp.minimum(self.pull_speed, self.turn_fraction
                                      * env.config.max_delta_rot
                                      * _distance_to_axis(info.p_s, g_pos)),
                          self.pull_speed) * self._ease(state)
        return reach_then_move(self, env, data, g_pos, g_quat, env.holding(data, info),
                               speed * v_star)

    def _ease(self, state: State) -> jax.Array:
        """1 while the part is farther than `ease_fraction` of its range from the goal end, falling
        linearly to 0 there; []."""
        p_s = state.info.p_s
        lo, hi = p_s.joint_range[0], p_s.joint_range[1]
        q = self.env.kinematic_params(state.data, state.info).q
        left = (hi - q if self.env.task.goal_sign > 0 else q - lo) / (hi - lo)
        return jnp.clip(left / self.ease_fraction, 0.0, 1.0)


def reach_then_move(expert: ReachGains, env, data, g_pos: jax.Array, g_quat: jax.Array,
                    holding: jax.Array, step: jax.Array,
                    release: jax.Array | bool = False, turn_held: jax.Array | bool = True
                    ) -> jax.Array:
    """The experts' rule with their `ReachGains`: approach the grasp (g_pos [3], g_quat [4])
    down the funnel and close on it; while `holding`, move the TCP by `step` [3] (kept on
    the grasp by `hold_gain`) and, with `turn_held` [], keep turning it to the grasp's
    orientation; `release` opens the fingers; [7]."""
    tcp_pos, tcp_quat = env.tcp_pose(data)
    approach = tf.quat_to_mat(g_quat)[:, 0]
    rot = tf.quat_to_axis_angle(tf.quat_mul(g_quat, tf.quat_conj(tcp_quat)))
    offset = tcp_pos - g_pos
    lateral = jnp.linalg.norm(offset - jnp.dot(offset, approach) * approach)
    misalignment = jnp.maximum(lateral / expert.funnel_radius,
                               jnp.linalg.norm(rot) / expert.funnel_angle)
    standoff = expert.pregrasp_distance * jnp.clip(misalignment, 0.0, 1.0)
    close = (holding | (jnp.linalg.norm(offset) < expert.close_radius)) & ~release
    target = jnp.where(holding, tcp_pos + step + expert.hold_gain * (g_pos - tcp_pos),
                       g_pos - standoff * approach)
    turn = jnp.where(holding & ~jnp.asarray(turn_held), 0.0, rot)
    gripper = jnp.where(close, 1.0, env.hand.command(expert.pregrasp_opening))
    return _action(env, target - tcp_pos, turn, gripper)


_OPEN = -1.0  # the gripper entry that opens the fingers fully, either gripper


def _action(env, move: jax.Array, rot: jax.Array, gripper: jax.Array) -> jax.Array:
    """The 7-D action of a TCP move [3] (m), a rotation [3] (axis-angle, rad) and the
    gripper entry [] (`Hand.command`); [7]."""
    cfg = env.config
    return jnp.concatenate([jnp.clip(move / cfg.max_delta_pos, -1.0, 1.0),
                            jnp.clip(rot / cfg.max_delta_rot, -1.0, 1.0),
                            jnp.asarray(gripper, jnp.float32)[None]])


@dataclasses.dataclass(frozen=True)
class StagedExpert(ReachGains):
    """The scripted expert of a staged task (`StagedEnv`): each stage with `reach_then_move` on
    the stage's object and v*, slowing over the last `ease_fraction` of a stage's progress
    (to `min_ease` of `pull_speed`), opening the fingers where the stage releases and, once
    every stage is done, holding the object `overshoot` m past the last goal, or rising clear
    of it where the last stage let it go. `hold_gain` is 0 and a held object's grasp is not
    turned to: a held free object moves with the hand, and following its grasp would follow
    its slip down or its swing about the fingers (a bowl's, turned further by the wrist). A
    fixture's part is pulled with `fixture_hold_gain` and its grasp turned to (the grasp moves
    and turns with the part, not with the hand), a hinged one without the slowing (a door's
    damping stops it where the pull ends; a drawer slides on). Once the part is let go, the
    empty hand backs off its handle along the grasp's approach until `retreat` m away, then,
    while its way to the next grasp crosses the part's footprint grown by `clearance` m (the
    open fingers' reach), rises over the part and crosses it (`_clear_fixture`), so the open
    fingers, which collide with the handle, a drawer's front and a door, pass above them."""

    env: StagedEnv
    hold_gain: float = dataclasses.field(default=0.0, kw_only=True)
    ease_fraction: float = 0.3
    min_ease: float = 0.25
    overshoot: float = 0.01
    fixture_hold_gain: float = 0.5
    retreat: float = 0.06
    clearance: float = 0.07

    def act(self, state: StagedState) -> jax.Array:
        """The 7-D action for one env state; [7]."""
        env, info, data = self.env, state.info, state.data
        view = env.view(data, info)
        values = env.stage_values(view, info.stage)
        g_pos, g_quat = Grasps(pos=values["grasp_pos"], quat=values["grasp_quat"]).nearest(
            *env.tcp_pose(data))
        on_fixture = values["obj"] == FIXTURE
        ease = jnp.clip((1.0 - values["progress"]) / self.ease_fraction, self.min_ease, 1.0)
        if info.fixture_ps is not None:
            ease = jnp.where(on_fixture & info.fixture_ps.revolute, 1.0, ease)
        # Done: keep the object at the last goal (an action of 0 would let the hand sag under
        # its load, the targets being relative to the measured pose), `overshoot` past it.
        hold = jnp.clip(values["goal"] + self.overshoot * values["v_star"]
                        - values["position"], -self.pull_speed, self.pull_speed)
        done = info.stage >= env.num_stages
        step = jnp.where(done, hold, self.pull_speed * ease * values["v_star"])
        gains = dataclasses.replace(self, hold_gain=jnp.where(on_fixture,
                                                              self.fixture_hold_gain,
                                                              self.hold_gain))
        act = reach_then_move(gains, env, data, g_pos, g_quat, values["held"], step,
                              values["releases"], turn_held=on_fixture)
        rise = _action(env, jnp.asarray([0.0, 0.0, self.pull_speed]), jnp.zeros(3), _OPEN)
        act = jnp.where(done & values["releases"], rise, act)  # let go: clear the object
        if view.fixture is None:
            return act
        return jnp.where(on_fixture | values["held"] | done, act,
                         self._clear_fixture(view, data, g_pos, act))

    def _clear_fixture(self, view, data, g_pos: jax.Array, act: jax.Array) -> jax.Array:
        """The empty hand's action away from the fixture's part: back off along its handle's
        grasp approach while within `retreat` of it; then, while the way to `g_pos` [3]
        crosses the part's footprint grown by `clearance`, rise to `clearance` above the
        part's top and cross it without descending (where `g_pos` is over the part, as an
        object on the cabinet above the drawer is: rise to its top or 1 cm under `g_pos`, the
        higher, then `act`); elsewhere `act`; [7]."""
        tcp_pos, tcp_quat = self.env.tcp_pose(data)
        part = view.fixture
        handle, handle_quat = part.grasps.nearest(tcp_pos, tcp_quat)
        approach = tf.quat_to_mat(handle_quat)[:, 0]
        back = _action(self.env, -self.pull_speed * approach, jnp.zeros(3), _OPEN)
        up = _action(self.env, jnp.asarray([0.0, 0.0, self.pull_speed]), jnp.zeros(3), _OPEN)
        lo, hi = part.part_lo[:2] - self.clearance, part.part_hi[:2] + self.clearance
        crosses = _segment_meets_box(tcp_pos[:2], g_pos[:2], lo, hi)
        over_part = jnp.all((g_pos[:2] >= lo) & (g_pos[:2] <= hi))
        top = part.part_hi[2]
        height = jnp.where(over_part, jnp.maximum(g_pos[2] - 0.01, top), top + self.clearance)
        away = jnp.linalg.norm(tcp_pos - handle) >= self.retreat
        level = jnp.where(over_part, act, act.at[2].set(jnp.maximum(act[2], 0.0)))
        across = jnp.where(tcp_pos[2] < height, up, level)
        return jnp.where(~away, back, jnp.where(crosses, across, act))


def _segment_meets_box(a: jax.Array, b: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
    """Whether the segment from a to b meets the box between corners lo and hi (slab test);
    [n] each -> []."""
    d = b - a
    d = jnp.where(jnp.abs(d) < 1e-9, 1e-9, d)
    t1, t2 = (lo - a) / d, (hi - a) / d
    t_in, t_out = jnp.max(jnp.minimum(t1, t2)), jnp.min(jnp.maximum(t1, t2))
    return (t_in <= t_out) & (t_out >= 0.0) & (t_in <= 1.0)


def scripted_expert(env: ArticulationEnv | StagedEnv) -> ScriptedExpert | StagedExpert:
    """The scripted expert of an env's task."""
    return StagedExpert(env) if isinstance(env, StagedEnv) else ScriptedExpert(env)


def _distance_to_axis(p_s, point: jax.Array) -> jax.Array:
    """Distance of `point` [3] from the joint axis line; []."""
    r = point - p_s.axis_origin
    return jnp.linalg.norm(r - jnp.dot(r, p_s.axis_dir) * p_s.axis_dir)


def episode_rollout(env: ArticulationEnv, policy: Policy, num_steps: int | None = None,
                    guide: GuideFn | None = None):
    """A jitted `rollout(keys, params=None) -> (final state, per-step metrics [T, B])` of
    `policy` from fresh resets, one env per key (rollout.run), guided by `guide` where given.
    Build it once and call it as often as needed: each call of a new one compiles."""
    num_steps = num_steps or env.config.episode_steps

    @jax.jit
    def run(keys: jax.Array, params=None):
        state = rollout.start(env, keys, params, guide)
        state, steps, _ = rollout.run(env, policy, params, state, keys[0], num_steps, guide)
        return state, steps.metrics

    return run


def success_by_instruction(env: ArticulationEnv, keys: jax.Array, solved: np.ndarray
                           ) -> dict[str, tuple[int, int]]:
    """{instruction: (episodes solved, episodes)} of one episode per key from a fresh reset
    (`solved` [B] bools, as `episode_rollout(env, ...)(keys)` ends them), for a task with one
    instruction per target part; {} for a task with one instruction."""
    if len(env.task.instructions) == 1:
        return {}
    target = np.asarray(jax.jit(jax.vmap(env.reset))(keys).info.target)
    solved = np.asarray(solved, bool)
    return {text: (int(solved[target == i].sum()), int((target == i).sum()))
            for i, text in enumerate(env.task.instructions)}


def expert_policy(expert: ScriptedExpert) -> Policy:
    """The scripted expert as a policy (it ignores the parameters and the key)."""
    return rollout.scripted(lambda state, key: jax.vmap(expert.act)(state))


def random_policy(env: ArticulationEnv) -> Policy:
    """Uniform random actions in [-1, 1]."""
    return rollout.scripted(lambda state, key: jax.random.uniform(
        key, (state.reward.shape[0], env.action_size), minval=-1, maxval=1))


def run_expert(env: ArticulationEnv, keys: jax.Array, num_steps: int | None = None,
               expert: ScriptedExpert | None = None) -> tuple[State, dict[str, jax.Array]]:
    """Roll the expert out on B envs (one per key) for one episode; returns the final state and
    per-step metrics [T, B]."""
    policy = expert_policy(expert or scripted_expert(env))
    return episode_rollout(env, policy, num_steps)(keys)


def expert_success_rate(env: ArticulationEnv, keys: jax.Array) -> jax.Array:
    """Fraction of B random instances the expert solves within one episode; []."""
    _, metrics = run_expert(env, keys, env.config.episode_steps)
    # The last step's latched flag is the episode's success (the env resets right after).
    return jnp.mean(metrics["episode_success"][-1])
