"""Single-instance articulated-object env: `reset(rng) -> State`, `step(state, action) -> State`.

Timing: the control step lasts `control_dt` (default 0.05 s, 20 Hz) = `control_dt / sim_dt`
physics substeps (default 5 × 0.01 s, implicit-fast integrator), stepped by the engine
`impl` names (sim/physics.py: MJX-JAX, or MuJoCo's C engine on a CPU). Episodes last
`episode_steps` control steps; hitting that is *truncation*, kept apart from termination
(`done = terminated | truncated`). A finished env is reset at once with a fresh random object
and pose (autoreset), and so is an env whose physics blew up (NaN/inf): that is counted in
`metrics['blowup']`, treated as a truncation, and never reaches the observation or the reward.

Action (7-D, clipped to [-1, 1]): TCP Δposition (× `max_delta_pos` m, world frame), Δrotation as
an axis-angle vector (× `max_delta_rot` rad, world frame), gripper (binary, as VLAs treat it:
> 0 closes the fingers, otherwise they open).
Targets are relative to the current measured pose and go to position actuators.

The env owns physics, observations (sage_jax/observation.py), success and autoreset; the reward
is the function it is built with (guidance/rewards.py's `ConceptReward` for the registered
tasks), called on the post-step state with the episode's guide. `step` is `advance` (control
and physics), `conclude` (reward, success, done) and `autoreset`; a trainer whose concept expert
re-estimates the guide from the post-step observation runs the three itself
(algos/rollout.py), so the reward and the guide are of the same state.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from sage_jax.concepts.assets import Grasps
from sage_jax.concepts.blueprints import (
    Blueprint,
    KinematicParams,
    Layout,
    Params,
    StructuralParams,
)
from sage_jax.observation import ACTION_SIZE
from sage_jax.sim import camera as cam
from sage_jax.sim import mjcf, physics
from sage_jax.sim.hand import GRIPPERS, Hand
from sage_jax.types import EpisodeContext, PyTreeNode

SUCCESS_MODES = ("half_range", "absolute")
ARTICULATED_SOLVER_ITERATIONS = 2
# Control steps an episode lasts unless the config or the task says otherwise.
EPISODE_STEPS = 100


class RewardFn(Protocol):
    """What an env is built with: the guide a new episode starts with, and the reward terms of
    a state from that guide and the episode's context ({name: []}, "reward" the total r_t);
    with `uses_potential`, the terms hold Φ of the state as "potential", which the env keeps
    for the next step's context (and sets afresh at each episode's first state)."""

    uses_potential: bool

    def initial_guide(self, params: Params, p_s: StructuralParams, q0: jax.Array) -> Any: ...

    def __call__(self, guide: Any, tcp_pos: jax.Array, tcp_quat: jax.Array, q_sim: jax.Array,
                 joint_range: jax.Array, success: jax.Array, episode: EpisodeContext
                 ) -> dict[str, jax.Array]: ...


def joint_success(dq: jax.Array, goal_sign: float, joint_range: jax.Array,
                  mode: str = "half_range") -> jax.Array:
    """Task success (paper appendix): the part moved more than half of its joint range toward
    the goal; mode "absolute" is the paper's looser alternative (motion > 0.01); [] -> bool []."""
    toward = goal_sign * dq
    if mode == "half_range":
        return toward > 0.5 * (joint_range[1] - joint_range[0])
    if mode == "absolute":
        return toward > 0.01
    raise ValueError(f"success mode '{mode}' unknown; allowed: {', '.join(SUCCESS_MODES)}")


@dataclasses.dataclass(frozen=True)
class Task:
    """A manipulation task on one concept: which way the part must move and from where.

    `instructions[i]` is the instruction when the blueprint's target is part i (one entry for a
    single-part object). `goal_sign` +1 opens (P_k increases), -1 closes; the target's initial
    P_k is drawn as a fraction of the joint range from `init_fraction` (other parts start at 0).
    `params` narrows the blueprint's ranges for this task (`Blueprint.narrow`'s form), e.g. the
    one part of a several-part object it acts on.
    """

    name: str
    blueprint: Blueprint
    instructions: tuple[str, ...]
    goal_sign: float
    init_fraction: tuple[float, float]
    params: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict, hash=False)


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Env settings (CPU-friendly defaults; the GPU uses the same with larger batches)."""

    control_dt: float = 0.05
    sim_dt: float = 0.01
    episode_steps: int | None = None  # None: the task's (EPISODE_STEPS; a staged task's own)
    max_delta_pos: float = 0.03
    max_delta_rot: float = 0.15
    start_jitter: float = 0.03
    solver_iterations: int | None = None  # None: the task's (ARTICULATED_SOLVER_ITERATIONS,
    # or free_objects.SOLVER's with free objects: a pinched box needs more)
    ls_iterations: int = 6
    impl: str = "auto"  # cpp (MuJoCo's C engine, on the host) on a CPU, else jax (physics.IMPLS)
    contacts: str = "minimal"  # or full: the whole hand against every object geom (mjcf.CONTACTS)
    gripper: str = "binary"  # or position: the action's last entry sets the opening (hand.GRIPPERS)
    camera: bool = False
    camera_width: int = 32
    camera_height: int = 32
    wrist_camera: bool = False  # a second image from the hand's own camera (needs camera)
    success_mode: str = "half_range"
    terminate_on_success: bool = False
    engage_distance: float = 0.03
    grasp_opening: float = 0.6
    object_points: int = 256
    part_weights: tuple[float, ...] | None = None  # None: a several-part task's target part
    # drawn uniformly; else each part's relative share of episodes (in the blueprint's order)

    def with_task_defaults(self, episode_steps: int) -> EnvConfig:
        """This config with the task's episode length where it leaves that to the task."""
        if self.episode_steps is not None:
            return self
        return dataclasses.replace(self, episode_steps=episode_steps)

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt / self.sim_dt))

    def __post_init__(self):
        n = self.control_dt / self.sim_dt
        if self.sim_dt <= 0 or self.control_dt <= 0 or abs(n - round(n)) > 1e-6 or n < 1:
            raise ValueError(f"control_dt ({self.control_dt}) must be a positive multiple of "
                             f"sim_dt ({self.sim_dt})")
        if self.episode_steps is not None and self.episode_steps < 1:
            raise ValueError(f"episode_steps must be >= 1 or null (the task's), got "
                             f"{self.episode_steps}")
        if self.solver_iterations is not None and self.solver_iterations < 1:
            raise ValueError(f"solver_iterations must be >= 1 or null (the task's), got "
                             f"{self.solver_iterations}")
        physics.check_impl(self.impl)
        if self.contacts not in mjcf.CONTACTS:
            raise ValueError(f"contacts '{self.contacts}' unknown; allowed: "
                             f"{', '.join(mjcf.CONTACTS)}")
        if self.gripper not in GRIPPERS:
            raise ValueError(f"gripper '{self.gripper}' unknown; allowed: {', '.join(GRIPPERS)}")
        if self.wrist_camera and not self.camera:
            raise ValueError("wrist_camera needs camera=true (the front camera gives the "
                             "concept expert its first-frame points)")
        if self.success_mode not in SUCCESS_MODES:
            raise ValueError(f"success_mode '{self.success_mode}' unknown; allowed: "
                             f"{', '.join(SUCCESS_MODES)}")
        weights = np.asarray(self.part_weights if self.part_weights is not None else [1.0])
        if not (np.all(np.isfinite(weights)) and np.all(weights >= 0) and weights.sum() > 0):
            raise ValueError(f"part_weights must be non-negative with a positive sum, got "
                             f"{list(self.part_weights)}")


class EpisodeInfo(PyTreeNode):
    """Per-env episode bookkeeping: rng [2], step [] int32, the object's free parameters, the
    target part's index [] int32, its model fields, P_s, the initial P_k, the latched success
    flag [], the guide (the reward function's: guidance/guide.py), Φ of the current state []
    (with a potential-shaped reward, else 0), and (with the camera) the target part's points in
    the episode's first frame [N, 3] with their count of visible pixels []."""

    rng: jax.Array
    step: jax.Array
    params: Params
    target: jax.Array
    fields: mjcf.ModelFields
    p_s: StructuralParams
    q0: jax.Array
    succeeded: jax.Array
    guide: Any
    potential: jax.Array
    object_points: jax.Array
    object_visible: jax.Array


class State(PyTreeNode):
    """Env state of one instance (batched with vmap by the caller)."""

    data: mjx.Data
    obs: dict[str, jax.Array]
    reward: jax.Array
    done: jax.Array
    truncated: jax.Array
    metrics: dict[str, jax.Array]
    info: EpisodeInfo


def restarted(data: mjx.Data, qpos: jax.Array, ctrl: jax.Array, new: jax.Array) -> mjx.Data:
    """Where `new`, the data restarted at qpos [nq] / ctrl [nu] at rest (only the fields
    mjx.step reads from the previous step); elsewhere as it is."""
    pick = lambda a, b: jnp.where(new, a, b)
    return data.replace(
        qpos=pick(qpos, data.qpos), qvel=pick(jnp.zeros_like(data.qvel), data.qvel),
        ctrl=pick(ctrl, data.ctrl), act=pick(jnp.zeros_like(data.act), data.act),
        qacc_warmstart=pick(jnp.zeros_like(data.qacc_warmstart), data.qacc_warmstart),
        time=pick(jnp.zeros_like(data.time), data.time))


def started(env, data: mjx.Data, info, qpos: jax.Array, ctrl: jax.Array,
            new: jax.Array) -> mjx.Data:
    """`restarted` for either env, with the camera followed by kinematics for the image (the
    episode's model fields `info.fields`)."""
    data = restarted(data, qpos, ctrl, new)
    if env.camera is not None:
        data = mjx.kinematics(info.fields.apply(env.mjx_model), data)
    return data


def concluded(env, state):
    """The post-step `state` of either env (`ArticulationEnv`, `StagedEnv`) with its reward
    terms, success, done and metrics: an env whose physics blew up is truncated and scores 0."""
    data, info = state.data, state.info
    blowup = ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)))
    success = env.success(data, info)
    truncated = (info.step >= env.config.episode_steps) | blowup
    terminated = (env.config.terminate_on_success & success) & ~blowup
    with jax.named_scope("reward"):
        terms = env.reward_terms(data, info, terminated | truncated, success)
    succeeded = info.succeeded | success
    if env.reward.uses_potential:
        info = info.replace(potential=jnp.where(blowup, info.potential, terms["potential"]))
    metrics = {k: jnp.where(blowup, 0.0, v.astype(jnp.float32)) for k, v in terms.items()}
    metrics["episode_success"] = succeeded.astype(jnp.float32)
    metrics["blowup"] = blowup.astype(jnp.float32)
    return state.replace(reward=metrics["reward"], done=terminated | truncated,
                         truncated=truncated, metrics=metrics,
                         info=info.replace(succeeded=succeeded))


def first_potential(env, data: mjx.Data, info, new: jax.Array):
    """Where `new`, the info with Φ of the episode's first state (a potential-shaped reward
    only), so no potential difference spans two episodes; either env's info."""
    if not env.reward.uses_potential:
        return info
    first = env.reward_terms(data, info)["potential"]
    return info.replace(potential=jnp.where(new, first, info.potential))


def part_cdf(weights: tuple[float, ...] | None, part_names: tuple[str, ...],
             ranges: Mapping, task_name: str) -> np.ndarray | None:
    """The cumulative shares [n_parts] of env.part_weights, None without them; ValueError
    naming env.part_weights where the task's target part is not drawn from all its parts."""
    if weights is None:
        return None
    full = (0.0, float(len(part_names)))
    drawn = tuple(map(float, ranges.get("target", {}).get("part", (0.0, 0.0))))
    if len(part_names) < 2 or drawn != full:
        acts_on = "one part" if len(part_names) < 2 else f"target.part in {list(drawn)}"
        raise ValueError(f"env.part_weights: task '{task_name}' does not draw its target from "
                         f"several parts (it acts on {acts_on}); leave part_weights null")
    if len(weights) != len(part_names):
        raise ValueError(f"env.part_weights gives {len(weights)} weights for task "
                         f"'{task_name}'s {len(part_names)} parts {list(part_names)}")
    share = np.asarray(weights, np.float64) / np.sum(weights)
    return np.cumsum(share).astype(np.float32)


class ArticulationEnv:
    """One task on one concept topology; names are resolved to ids once, here."""

    def __init__(self, task: Task, reward: RewardFn, config: EnvConfig | None = None,
                 param_ranges: Mapping | None = None):
        self.task = task
        self.reward = reward
        self.config = (config or EnvConfig()).with_task_defaults(EPISODE_STEPS)
        self.blueprint = task.blueprint
        self.param_ranges = param_ranges or self.blueprint.param_ranges
        if len(task.instructions) != len(self.blueprint.parts):
            raise ValueError(f"task '{task.name}' gives {len(task.instructions)} instructions "
                             f"for {len(self.blueprint.parts)} parts")
        self._part_cdf = part_cdf(self.config.part_weights, self.blueprint.part_names,
                                  self.param_ranges, task.name)
        self.scene = mjcf.build(self.blueprint,
                                self.config.solver_iterations or ARTICULATED_SOLVER_ITERATIONS,
                                self.config.ls_iterations, self.config.sim_dt,
                                self.config.contacts)
        mj = self.scene.mj_model
        self.mj_model = mj
        self.mjx_model = self.scene.mjx_model
        self.hand = Hand(mj, self.config.max_delta_pos, self.config.max_delta_rot,
                         self.config.gripper)
        jid = lambda n: mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n)
        self._part_qadr = np.array([mj.jnt_qposadr[jid(n)] for n in self.blueprint.joint_names])
        self._data0 = mjx.make_data(mj)
        camera = lambda name: cam.Camera.from_model(mj, name, self.config.camera_width,
                                                    self.config.camera_height,
                                                    self.blueprint.part_names)
        self.camera = camera("front") if self.config.camera else None
        self.wrist_camera = camera("wrist") if self.config.wrist_camera else None
        self.physics = physics.make(self.config.impl, mj, self.mjx_model, self.config.substeps)

    def with_reward(self, reward: RewardFn) -> ArticulationEnv:
        """The same env (model, camera, ids shared) with another reward function."""
        env = copy.copy(self)
        env.reward = reward
        return env

    # ---- reset -----------------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        """A new random object, initial joint state and gripper pose."""
        info, qpos, ctrl = self._new_episode(rng)
        data = started(self, self._data0, info, qpos, ctrl, jnp.ones((), bool))
        info = first_potential(self, data, info, jnp.ones((), bool))
        image = self._render(data, info)
        info = self._first_frame(info, image, jnp.ones((), bool))
        zero = jnp.zeros((), jnp.float32)
        return State(data=data, obs=self._observe(data, info, image), reward=zero,
                     done=jnp.zeros((), bool), truncated=jnp.zeros((), bool),
                     metrics=self._metric_template(data, info), info=info)

    def _new_episode(self, rng: jax.Array) -> tuple[EpisodeInfo, jax.Array, jax.Array]:
        """Sample an object and start state: its info, qpos [nq] and ctrl [nu]."""
        with jax.named_scope("reset"):
            rng, k_obj, k_q, k_hand = jax.random.split(rng, 4)
            params = self._weighted_target(self.blueprint.sample(k_obj, self.param_ranges))
            target = self.blueprint.target(params)
            fields = self.scene.fields(self.blueprint.layout(params))
            p_s = self.blueprint.structural_params(params)
            lo, hi = self.task.init_fraction
            frac = jax.random.uniform(k_q, (), jnp.float32, lo, hi)
            q0 = p_s.joint_range[0] + frac * (p_s.joint_range[1] - p_s.joint_range[0])
            jitter = self.config.start_jitter * jax.random.uniform(k_hand, (3,), jnp.float32,
                                                                   -1.0, 1.0)
            qpos, ctrl = self.hand.start(
                self._data0.qpos.at[jnp.asarray(self._part_qadr)[target]].set(q0), jitter)
            guide = self.reward.initial_guide(params, p_s, q0)
            n = self.config.object_points if self.camera is not None else 0
            info = EpisodeInfo(rng=rng, step=jnp.zeros((), jnp.int32), params=params,
                               target=target, fields=fields, p_s=p_s, q0=q0,
                               succeeded=jnp.zeros((), bool), guide=guide,
                               potential=jnp.zeros((), jnp.float32),
                               object_points=jnp.zeros((n, 3), jnp.float32),
                               object_visible=jnp.zeros((), jnp.int32))
            return info, qpos, ctrl

    def _weighted_target(self, params: Params) -> Params:
        """`params` with target.part mapped from its uniform draw through the CDF of
        `part_weights` (unchanged without them), so part i starts a share w_i / Σw."""
        if self._part_cdf is None:
            return params
        lo, hi = self.param_ranges["target"]["part"]
        u = (params["target"]["part"] - lo) / (hi - lo)
        part = jnp.minimum(jnp.searchsorted(jnp.asarray(self._part_cdf), u, side="right"),
                           len(self._part_cdf) - 1)
        return {**params, "target": {**params["target"], "part": part.astype(jnp.float32)}}

    def _render(self, data: mjx.Data, info: EpisodeInfo) -> dict[str, jax.Array] | None:
        """The camera's depth, segmentation and point map (camera.render), and the wrist
        camera's depth and segmentation as wrist_depth / wrist_seg; None without a camera."""
        if self.camera is None:
            return None
        model = info.fields.apply(self.mjx_model)
        image = self.camera.render(model, data, info.target)
        if self.wrist_camera is not None:
            wrist = self.wrist_camera.render(model, data, info.target)
            image = {**image, "wrist_depth": wrist["depth"], "wrist_seg": wrist["seg"]}
        return image

    def _first_frame(self, info: EpisodeInfo, image: dict[str, jax.Array] | None,
                     new: jax.Array) -> EpisodeInfo:
        """Where `new`, the target part's points [N, 3] from the episode's first camera frame
        (what the concept expert instantiates its concept from); without the camera, as is."""
        if image is None:
            return info
        key = jax.random.fold_in(info.rng, 1)
        points, count = cam.part_point_cloud(key, image["points"], image["seg"],
                                             self.config.object_points)
        return info.replace(object_points=jnp.where(new, points, info.object_points),
                            object_visible=jnp.where(new, count, info.object_visible))

    # ---- step ------------------------------------------------------------------------------
    def step(self, state: State, action: jax.Array) -> State:
        """Apply one 7-D action for `substeps` physics steps, score it, autoreset if done."""
        return self.autoreset(self.conclude(self.advance(state, action, observe=False)))

    def advance(self, state: State, action: jax.Array, observe: bool = True) -> State:
        """Control and physics of one action: the post-step state (step count advanced), with
        its observation when `observe` (what a guide estimated from the observation reads;
        without, the observation is the previous one; keys a guide added to it are carried
        either way); reward and done are `conclude`'s."""
        info = state.info
        with jax.named_scope("control"):
            ctrl = self.hand.control(state.data.qpos, action)
        with jax.named_scope("physics"):
            data = self.physics(info.fields, state.data.replace(ctrl=ctrl))
        info = info.replace(step=info.step + 1)
        obs = ({**state.obs, **self._observe(data, info, self._render(data, info))} if observe
               else state.obs)
        return state.replace(data=data, obs=obs, info=info)

    def conclude(self, state: State) -> State:
        """The reward terms, success and done of a post-step state (`advance`), from the
        episode's guide (`concluded`)."""
        return concluded(self, state)

    def autoreset(self, state: State) -> State:
        """Where done, a new episode with a fresh object (its first observation); else the
        state with its observation taken now (keys a guide added carried, for it to renew)."""
        done = state.done
        new_info, qpos, ctrl = self._new_episode(state.info.rng)
        info = jax.tree.map(lambda a, b: jnp.where(done, a, b), new_info, state.info)
        data = started(self, state.data, info, qpos, ctrl, done)
        info = first_potential(self, data, info, done)
        image = self._render(data, info)
        info = self._first_frame(info, image, done)
        return state.replace(data=data, obs={**state.obs, **self._observe(data, info, image)},
                             info=info)

    def observe(self, state: State) -> dict[str, jax.Array]:
        """The observation of a state as it is now (a post-step state of `advance(...,
        observe=False)` still carries the previous one); {key: [...]}."""
        return self._observe(state.data, state.info, self._render(state.data, state.info))

    # ---- observation & reward ----------------------------------------------------------------
    def tcp_pose(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """TCP position [3] and orientation quaternion [4], from the joint positions."""
        return self.hand.tcp_pose(data)

    def gripper_opening(self, data: mjx.Data) -> jax.Array:
        """Finger opening as a fraction of the stroke (1 open, 0 shut); []."""
        return self.hand.opening(data)

    def kinematic_params(self, data: mjx.Data, info: EpisodeInfo) -> KinematicParams:
        """Ground-truth P_k^t of the target part from the simulator."""
        return KinematicParams(q=data.qpos[jnp.asarray(self._part_qadr)[info.target]])

    def grasp_set(self, data: mjx.Data, info: EpisodeInfo) -> Grasps:
        """G_set in the world frame at the current P_k (the true instance)."""
        return self.blueprint.grasp_set(info.params, info.p_s,
                                        self.kinematic_params(data, info))

    def nearest_grasp(self, data: mjx.Data, info: EpisodeInfo) -> tuple[jax.Array, jax.Array]:
        """The grasp of G_set nearest the TCP by the pose distance Dist: position [3], quat [4]."""
        return self.grasp_set(data, info).nearest(*self.tcp_pose(data))

    def holding(self, data: mjx.Data, info: EpisodeInfo) -> jax.Array:
        """Whether the gripper holds the part (the simulator's view: the true G_set); []."""
        return self.holds(self.grasp_set(data, info), data)

    def holds(self, grasps: Grasps, data: mjx.Data) -> jax.Array:
        """Whether the gripper holds a part with grasp set `grasps` (world frame): TCP within
        `engage_distance` of one of them and the fingers commanded shut and closed below
        `grasp_opening` of their stroke; []."""
        return (self.hand.near(grasps.pos, data, self.config.engage_distance)
                & self.hand.closing(data)
                & (self.gripper_opening(data) < self.config.grasp_opening))

    def success(self, data: mjx.Data, info: EpisodeInfo) -> jax.Array:
        """Whether the target part has moved far enough toward the goal (`success_mode`); []."""
        dq = self.kinematic_params(data, info).q - info.q0
        return joint_success(dq, self.task.goal_sign, info.p_s.joint_range,
                             self.config.success_mode)

    def reward_terms(self, data: mjx.Data, info: EpisodeInfo, final: jax.Array | bool = False,
                     success: jax.Array | None = None) -> dict[str, jax.Array]:
        """The reward function's terms of a state, from the episode's guide and context (`final`:
        whether this step ends the episode; `success`: the state's, where the caller has it
        already); {name: []}."""
        tcp_pos, tcp_quat = self.tcp_pose(data)
        episode = EpisodeContext(potential=info.potential, succeeded=info.succeeded,
                                 final=jnp.asarray(final))
        success = self.success(data, info) if success is None else success
        return self.reward(info.guide, tcp_pos, tcp_quat, self.kinematic_params(data, info).q,
                           info.p_s.joint_range, success, episode)

    def _metric_template(self, data: mjx.Data, info: EpisodeInfo) -> dict[str, jax.Array]:
        """Zeros of every step metric (the reward's terms and the env's own); {name: []}."""
        names = (*self.reward_terms(data, info), "episode_success", "blowup")
        return {k: jnp.zeros((), jnp.float32) for k in names}

    def _observe(self, data: mjx.Data, info: EpisodeInfo,
                 image: dict[str, jax.Array] | None) -> dict[str, jax.Array]:
        """proprio [14]: TCP pos, TCP rotation (first two columns), gripper opening, TCP
        velocity, elapsed fraction of the episode (fixed-horizon episodes make time part of the
        state); privileged [11]: nearest grasp of G_set − TCP, P_k fraction, ΔP_k fraction, axis
        direction, axis origin − TCP; instruction [] int32 (index into the task's
        instructions); with the camera: depth [H, W], seg [H, W] (the target part labelled),
        object_points [N, 3] (the target part's points in the episode's first frame); with the
        wrist camera also wrist_depth [H, W], wrist_seg [H, W]."""
        with jax.named_scope("observe"):
            tcp_pos, _ = self.tcp_pose(data)
            elapsed = info.step.astype(jnp.float32) / self.config.episode_steps
            proprio = self.hand.proprio(data, elapsed)
            p_s = info.p_s
            span = p_s.joint_range[1] - p_s.joint_range[0]
            q = self.kinematic_params(data, info).q
            privileged = jnp.concatenate([
                self.nearest_grasp(data, info)[0] - tcp_pos,
                ((q - p_s.joint_range[0]) / span)[None], ((q - info.q0) / span)[None],
                p_s.axis_dir, p_s.axis_origin - tcp_pos])
            obs = {"proprio": proprio, "privileged": privileged, "instruction": info.target}
            if image is not None:
                obs["depth"], obs["seg"] = image["depth"], image["seg"]
                obs["object_points"] = info.object_points
                obs.update({k: v for k, v in image.items() if k.startswith("wrist_")})
            return obs

    def with_part_position(self, state: State, q: jax.Array) -> State:
        """The state with the target part's joint set to q (at rest, kinematics not run)."""
        adr = jnp.asarray(self._part_qadr)[state.info.target]
        return state.replace(data=state.data.replace(qpos=state.data.qpos.at[adr].set(q)))

    def part_point_cloud(self, state: State, key: jax.Array, num_points: int = 2048,
                         resolution: int = 64, noise_std: float = 0.0):
        """The target part's point cloud as the front camera sees it at `resolution`², with
        self-occlusion: points [N, 3] and the count of visible part pixels []."""
        camera = cam.Camera.from_model(self.mj_model, "front", resolution, resolution,
                                       self.blueprint.part_names)
        model = state.info.fields.apply(self.mjx_model)
        image = camera.render(model, mjx.kinematics(model, state.data), state.info.target)
        return cam.part_point_cloud(key, image["points"], image["seg"], num_points, noise_std)

    def episode_layout(self, info: EpisodeInfo) -> Layout:
        """The layout of one episode's instance (for its MJCF: `scene.instance_xml`)."""
        return self.blueprint.layout(info.params)

    @property
    def observation_size(self) -> dict[str, tuple[int, ...]]:
        """Shape of every observation entry (via jax.eval_shape, nothing is run)."""
        obs = jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs
        return {k: v.shape for k, v in obs.items()}

    @property
    def action_size(self) -> int:
        return ACTION_SIZE
