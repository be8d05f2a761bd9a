"""Multi-stage tasks on free objects: `StagedEnv`, with the interface of `ArticulationEnv`
(`reset`, `step` = `advance` + `conclude` + `autoreset`, the same 7-D action and proprio).

A task is a sequence of stages, each on one of the task's objects, with a progress coordinate
(its ΔP_k, a fraction that is 1 at the stage's goal), a direction v* for the held object, a
goal point and a test. The active stage index k advances (and never falls back) when its test
holds; the task succeeds at a step when every stage has been done and the last test holds
there. The reward follows the active stage (guidance/rewards.py's `StagedReward`); the stage
index is in the observation.

The stages are in `sim/stages.py`.

A task's objects have roles (`StagedTask.roles`): graspable ones move on free joints; supports
(`StagedTask.supports`) are static bodies free objects rest on; objects no stage reads are
static and collide with nothing. A task may also have one fixture (`stages.Fixture`): its
geoms named in `Fixture.supports` hold free objects (a cabinet's top, a drawer's box, a
microwave's floor), and objects listed in `StagedTask.on_fixture` start on its top.

An object is held when the TCP is within `engage_distance` of one of its grasps with the
fingers commanded shut and still apart (closed on something: an empty grip shuts them).
Objects keep the mass of their mid-range size (mass is not a per-instance field).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from sage_jax.concepts import transforms as tf
from sage_jax.concepts.assets import Grasps
from sage_jax.concepts.blueprints import (
    BodyPose,
    KinematicParams,
    Layout,
    Params,
    RangeTree,
    StructuralParams,
    interaction_direction,
)
from sage_jax.concepts.free_objects import SOLVER, FreeObject
from sage_jax.observation import ACTION_SIZE
from sage_jax.sim import camera as cam
from sage_jax.sim import mjcf, physics
from sage_jax.sim.env import EPISODE_STEPS, EnvConfig, concluded, first_potential, started
from sage_jax.sim.hand import Hand
from sage_jax.sim.stages import (
    FIXTURE,
    MOUTH,
    Articulate,
    Fixture,
    FixtureView,
    ObjectsView,
    Stage,
)
from sage_jax.types import EpisodeContext, PyTreeNode

# Fingers commanded shut but further apart than this fraction of their stroke hold something.
HELD_OPENING = 0.15

@dataclasses.dataclass(frozen=True)
class StagedTask:
    """A task of `stages` on free `objects`; `placements` narrows objects' pose ranges
    (object name -> pose name -> (lo, hi)) so that they start apart; `supports` indexes the
    objects others are set on (static); `fixture` is an articulated object, and the objects
    `on_fixture` indexes start on its top, their pose's x, y and yaw in its frame;
    `episode_steps` is its episode's length where the env config leaves that to the task."""

    name: str
    objects: tuple[FreeObject, ...]
    stages: tuple[Stage, ...]
    instruction: str
    placements: Mapping[str, Mapping[str, tuple[float, float]]] = dataclasses.field(
        default_factory=dict)
    supports: tuple[int, ...] = ()
    fixture: Fixture | None = None
    on_fixture: tuple[int, ...] = ()
    episode_steps: int = EPISODE_STEPS

    def __post_init__(self):
        uses_fixture = any({FIXTURE, MOUTH} & set(s.objects) for s in self.stages)
        uses_fixture = uses_fixture or self.on_fixture
        if uses_fixture and self.fixture is None:
            raise ValueError(f"task '{self.name}': a stage or on_fixture reads a fixture, "
                             "and the task has none")
        if self.fixture is not None and not any(isinstance(s, Articulate)
                                                for s in self.stages):
            raise ValueError(f"task '{self.name}' has a fixture and no Articulate stage")
        if any(self.roles[i] != "graspable" for i in self.on_fixture):
            raise ValueError(f"task '{self.name}': on_fixture {self.on_fixture} must index "
                             "graspable objects (a stage moves them)")

    @property
    def instructions(self) -> tuple[str, ...]:
        """One instruction naming the whole task."""
        return (self.instruction,)

    @property
    def passive(self) -> tuple[int, ...]:
        """The objects no stage reads (distractors): static bodies at their sampled pose,
        colliding with nothing."""
        used = {i for stage in self.stages for i in stage.objects} | set(self.supports)
        return tuple(i for i in range(len(self.objects)) if i not in used)

    @property
    def roles(self) -> tuple[str, ...]:
        """Each object's role, its geoms' class (`mjcf.ROLES`)."""
        return tuple("support" if i in self.supports else "passive" if i in self.passive
                     else "graspable" for i in range(len(self.objects)))

    def ranges(self, obj: FreeObject) -> RangeTree:
        """The object's parameter ranges with this task's placement."""
        return {**obj.param_ranges,
                "pose": {**obj.param_ranges["pose"], **self.placements.get(obj.name, {})}}


class StagedInfo(PyTreeNode):
    """Per-env episode bookkeeping: rng [2], step [] int32, each object's free parameters, the
    model fields, the objects' start positions [n, 3], the active stage [] int32, the latched
    success flag [], Φ of the current state [] (potential shaping, else 0) and, with a
    fixture, its free parameters and its part's P_s."""

    rng: jax.Array
    step: jax.Array
    params: tuple[Params, ...]
    fields: mjcf.ModelFields
    start: jax.Array
    stage: jax.Array
    succeeded: jax.Array
    potential: jax.Array
    fixture_params: Params | None = None
    fixture_ps: StructuralParams | None = None


class StagedState(PyTreeNode):
    """Env state of one instance (batched with vmap by the caller)."""

    data: mjx.Data
    obs: dict[str, jax.Array]
    reward: jax.Array
    done: jax.Array
    truncated: jax.Array
    metrics: dict[str, jax.Array]
    info: StagedInfo


def _select(values: list, index: jax.Array):
    """values[index] of a list of equally shaped pytrees, under jit."""
    return jax.tree.map(lambda *xs: jnp.stack(xs)[index], *values)


class StagedEnv:
    """A staged task's env; the free objects' scene is compiled once, sizes vary per env.
    With the camera its images label the active stage's object as the part, the task's other
    objects as the carcass and the table as the floor."""

    def __init__(self, task: StagedTask, reward, config: EnvConfig | None = None):
        self.task = task
        self.reward = reward
        self.config = (config or EnvConfig()).with_task_defaults(task.episode_steps)
        if self.config.part_weights is not None:
            raise ValueError(f"env.part_weights: staged task '{task.name}' has no part to "
                             f"draw (its stages fix each target); leave part_weights null")
        iterations = self.config.solver_iterations or SOLVER["solver_iterations"]
        fixture = task.fixture
        self.scene = mjcf.build_free(task.objects, iterations, self.config.ls_iterations,
                                     self.config.sim_dt, task.roles,
                                     fixture.blueprint if fixture else None,
                                     fixture.supports if fixture else (),
                                     table=fixture is None or fixture.on_table)
        mj = self.mj_model = self.scene.mj_model
        self.mjx_model = self.scene.mjx_model
        self.hand = Hand(mj, self.config.max_delta_pos, self.config.max_delta_rot,
                         self.config.gripper)
        jid = lambda n: mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n)
        # qpos addresses of the free joints, by object (None: a static object).
        self._object_qadr = [None if role != "graspable" else
                             int(mj.jnt_qposadr[jid(f"{o.name}_joint")])
                             for o, role in zip(task.objects, task.roles, strict=True)]
        # qpos addresses of the fixture's part joints, by part.
        self._fixture_qadr = np.asarray([mj.jnt_qposadr[jid(n)]
                                         for n in fixture.blueprint.joint_names]
                                        if fixture else [], np.int32)
        self._data0 = mjx.make_data(mj)
        # The camera's movable parts: the objects, then the fixture's parts.
        parts = tuple(o.name for o in task.objects) + (fixture.blueprint.part_names
                                                       if fixture else ())
        camera = lambda name: cam.Camera.from_model(mj, name, self.config.camera_width,
                                                    self.config.camera_height, parts)
        self.camera = camera("front") if self.config.camera else None
        self.wrist_camera = camera("wrist") if self.config.wrist_camera else None
        self.physics = physics.make(self.config.impl, mj, self.mjx_model, self.config.substeps)

    def with_reward(self, reward) -> StagedEnv:
        """The same env (model and ids shared) with another reward function."""
        env = copy.copy(self)
        env.reward = reward
        return env

    @property
    def num_stages(self) -> int:
        return len(self.task.stages)

    # ---- reset -----------------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> StagedState:
        """New random objects at rest on the table and a jittered gripper pose."""
        info, qpos, ctrl = self._new_episode(rng)
        data = started(self, self._data0, info, qpos, ctrl, jnp.ones((), bool))
        info = first_potential(self, data, info, jnp.ones((), bool))
        zero = jnp.zeros((), jnp.float32)
        return StagedState(data=data, obs=self._observe(data, info), reward=zero,
                           done=jnp.zeros((), bool), truncated=jnp.zeros((), bool),
                           metrics=self._metric_template(data, info), info=info)

    def _new_episode(self, rng: jax.Array) -> tuple[StagedInfo, jax.Array, jax.Array]:
        """Sample the objects and the start state: its info, qpos [nq] and ctrl [nu]."""
        with jax.named_scope("reset"):
            rng, k_hand, k_fixture, *k_obj = jax.random.split(rng, 3 + len(self.task.objects))
            objects, fixture = self.task.objects, self.task.fixture
            params = tuple(o.sample(k, self.task.ranges(o)) for o, k in zip(objects, k_obj,
                                                                            strict=True))
            f_params = fixture.blueprint.sample(k_fixture, fixture.ranges) if fixture else None
            layouts = [o.layout(p) for o, p in zip(objects, params, strict=True)]
            if fixture:
                layouts.append(fixture.blueprint.layout(f_params))
            fields = self.scene.fields(mjcf.merge_layouts(layouts))
            poses = [self._start_pose(i, p, f_params) for i, p in enumerate(params)]
            qpos = self._data0.qpos
            for adr, pose in zip(self._object_qadr, poses, strict=True):
                if adr is not None:
                    qpos = qpos.at[adr:adr + 7].set(jnp.concatenate([pose.pos, pose.quat]))
            jitter = self.config.start_jitter * jax.random.uniform(k_hand, (3,), jnp.float32,
                                                                   -1.0, 1.0)
            qpos, ctrl = self.hand.start(qpos, jitter)
            f_ps = fixture.blueprint.structural_params(f_params) if fixture else None
            start = jnp.stack([p.pos for p in poses])
            if fixture:  # its mouth and receptacle where they will be once it is opened
                stage = next(s for s in self.task.stages if isinstance(s, Articulate))
                q = fixture.joint_at(f_ps, stage.fraction)
                start = jnp.concatenate([start, fixture.mouth(f_params, f_ps, q)[None],
                                         fixture.receptacle(f_params, f_ps, q)[None]])
            info = StagedInfo(rng=rng, step=jnp.zeros((), jnp.int32), params=params,
                              fields=fields, start=start, stage=jnp.zeros((), jnp.int32),
                              succeeded=jnp.zeros((), bool),
                              potential=jnp.zeros((), jnp.float32),
                              fixture_params=f_params, fixture_ps=f_ps)
            return info, qpos, ctrl

    def _start_pose(self, index: int, p: Params, fixture_params: Params | None) -> BodyPose:
        """Where object `index` starts: at rest on the table, or on the fixture's top with its
        placement in the fixture's frame (`StagedTask.on_fixture`)."""
        pose = self.task.objects[index].rest_pose(p)
        if index not in self.task.on_fixture:
            return pose
        fixture = self.task.fixture
        frame = fixture.blueprint.object_pose(fixture_params)
        local = pose.pos.at[2].set(fixture.top(fixture_params))
        return BodyPose(pos=frame.pos + tf.quat_rotate(frame.quat, local),
                        quat=tf.quat_mul(frame.quat, pose.quat))

    # ---- the objects and the stages --------------------------------------------------------
    def view(self, data: mjx.Data, info: StagedInfo) -> ObjectsView:
        """The objects as the stages read them."""
        poses = [o.rest_pose(p) if a is None else
                 BodyPose(pos=data.qpos[a:a + 3], quat=data.qpos[a + 3:a + 7])
                 for o, p, a in zip(self.task.objects, info.params, self._object_qadr,
                                    strict=True)]
        pos = jnp.stack([pose.pos for pose in poses])
        quat = jnp.stack([pose.quat for pose in poses])
        grasps = [o.world_grasps(p, pos[i], quat[i])
                  for i, (o, p) in enumerate(zip(self.task.objects, info.params, strict=True))]
        grasps = Grasps(pos=jnp.stack([g.pos for g in grasps]),
                        quat=jnp.stack([g.quat for g in grasps]))
        closed_on = self.hand.closing(data) & (self.hand.opening(data) > HELD_OPENING)
        held = jnp.stack([self.hand.near(g, data, self.config.engage_distance)
                          for g in grasps.pos]) & closed_on
        seat = jnp.stack([o.seat_height(p) for o, p in zip(self.task.objects, info.params,
                                                             strict=True)])
        view = ObjectsView(pos=pos, quat=quat, start=info.start, grasps=grasps, held=held,
                           seat=seat)
        if self.task.fixture is None:
            return view
        return self._with_fixture(view, data, info, closed_on)

    def _with_fixture(self, view: ObjectsView, data: mjx.Data, info: StagedInfo,
                      closed_on: jax.Array) -> ObjectsView:
        """The view with the fixture's rows (its mouth and receptacle) and `FixtureView`;
        `closed_on`: whether the fingers are shut on something []."""
        fixture, p, p_s = self.task.fixture, info.fixture_params, info.fixture_ps
        blueprint = fixture.blueprint
        q = data.qpos[jnp.asarray(self._fixture_qadr)[blueprint.target(p)]]
        grasps = blueprint.grasp_set(p, p_s, KinematicParams(q=q))
        held = self.hand.near(grasps.pos, data, self.config.engage_distance) & closed_on
        part = blueprint.part_pose(p_s, KinematicParams(q=q))
        rows = lambda a, mouth, receptacle: jnp.concatenate(
            [a, jnp.stack([jnp.asarray(mouth, a.dtype), jnp.asarray(receptacle, a.dtype)])])
        lo, hi = fixture.part_bounds(p, p_s, q)
        return view.replace(
            pos=rows(view.pos, fixture.mouth(p, p_s, q), fixture.receptacle(p, p_s, q)),
            quat=rows(view.quat, part.quat, part.quat), held=rows(view.held, False, held),
            seat=rows(view.seat, 0.0, 0.0),
            fixture=FixtureView(fraction=fixture.fraction_of(p_s, q),
                                span=p_s.joint_range[1] - p_s.joint_range[0], grasps=grasps,
                                v_star=interaction_direction(p_s, grasps.pos[0],
                                                             fixture.goal_sign),
                                part_lo=lo, part_hi=hi))

    def stage_values(self, view: ObjectsView, stage: jax.Array) -> dict[str, jax.Array]:
        """The active stage's progress [] (1 at its goal), v* [3], goal point [3], test [],
        release flag [], its object's index [], grasps [K, 3], [K, 4], the point it moves [3]
        and whether that is held []; past the last stage, the last stage's."""
        values = [{"progress": s.progress(view), "v_star": s.direction(view),
                   "goal": s.goal(view), "done": s.done(view), "releases": s.releases(view),
                   "grasp_pos": s.grasps(view).pos, "grasp_quat": s.grasps(view).quat,
                   "position": s.position(view), "held": view.held[s.obj],
                   "obj": jnp.asarray(s.obj, jnp.int32)}
                  for s in self.task.stages]
        # A fixture's grasp set may be larger than an object's: repeat grasps up to the
        # largest (the nearest is unchanged), so the stages' values stack.
        k = max(v["grasp_pos"].shape[0] for v in values)
        for v in values:
            for key in ("grasp_pos", "grasp_quat"):
                v[key] = jnp.pad(v[key], ((0, k - v[key].shape[0]), (0, 0)), mode="edge")
        return _select(values, jnp.minimum(stage, self.num_stages - 1))

    def advance_stage(self, stage: jax.Array, view: ObjectsView) -> jax.Array:
        """The stage index after this state: the next where the active stage's test holds
        (at most one stage per step; the index never falls back); [] int32."""
        done = self.stage_values(view, stage)["done"] & (stage < self.num_stages)
        return stage + done.astype(jnp.int32)

    def success(self, data: mjx.Data, info: StagedInfo) -> jax.Array:
        """Whether every stage has been done and the last one's test holds now; []."""
        last = self.task.stages[-1].done(self.view(data, info))
        return (info.stage >= self.num_stages) & last

    # ---- step ------------------------------------------------------------------------------
    def step(self, state: StagedState, action: jax.Array) -> StagedState:
        """Apply one 7-D action for `substeps` physics steps, score it, autoreset if done."""
        return self.autoreset(self.conclude(self.advance(state, action, observe=False)))

    def advance(self, state: StagedState, action: jax.Array, observe: bool = True
                ) -> StagedState:
        """Control and physics of one action, and the stage it leaves the task in: the
        post-step state (its observation only with `observe`)."""
        info = state.info
        with jax.named_scope("physics"):
            data = self.physics(info.fields,
                                state.data.replace(ctrl=self.hand.control(state.data.qpos, action)))
        stage = self.advance_stage(info.stage, self.view(data, info))
        info = info.replace(step=info.step + 1, stage=stage)
        obs = self._observe(data, info) if observe else state.obs
        return state.replace(data=data, obs=obs, info=info)

    def conclude(self, state: StagedState) -> StagedState:
        """The reward terms, success and done of a post-step state (`env.concluded`), and the
        stage index as a metric."""
        state = concluded(self, state)
        return state.replace(metrics={**state.metrics,
                                      "stage": state.info.stage.astype(jnp.float32)})

    def autoreset(self, state: StagedState) -> StagedState:
        """Where done, a new episode with fresh objects; the observation taken now."""
        done = state.done
        new_info, qpos, ctrl = self._new_episode(state.info.rng)
        info = jax.tree.map(lambda a, b: jnp.where(done, a, b), new_info, state.info)
        data = started(self, state.data, info, qpos, ctrl, done)
        info = first_potential(self, data, info, done)
        return state.replace(data=data, obs=self._observe(data, info), info=info)

    def observe(self, state: StagedState) -> dict[str, jax.Array]:
        """The observation of a state as it is now."""
        return self._observe(state.data, state.info)

    # ---- observation & reward ----------------------------------------------------------------
    def tcp_pose(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """TCP position [3] and orientation quaternion [4]."""
        return self.hand.tcp_pose(data)

    def grasp_set(self, data: mjx.Data, info: StagedInfo) -> Grasps:
        """G_set of the active stage's object in the world frame; [K, 3], [K, 4]."""
        values = self.stage_values(self.view(data, info), info.stage)
        return Grasps(pos=values["grasp_pos"], quat=values["grasp_quat"])

    def nearest_grasp(self, data: mjx.Data, info: StagedInfo) -> tuple[jax.Array, jax.Array]:
        """The active stage's grasp nearest the TCP by Dist: position [3], quat [4]."""
        return self.grasp_set(data, info).nearest(*self.tcp_pose(data))

    def kcs_target(self, data: mjx.Data, info: StagedInfo) -> tuple[jax.Array, jax.Array]:
        """v*_t of the active stage [3] and whether the gripper holds its object []."""
        view = self.view(data, info)
        values = self.stage_values(view, info.stage)
        return values["v_star"], values["held"] & (info.stage < self.num_stages)

    def reward_terms(self, data: mjx.Data, info: StagedInfo, final: jax.Array | bool = False,
                     success: jax.Array | None = None) -> dict[str, jax.Array]:
        """The reward function's terms of a state (`final`: whether this step ends the
        episode; `success`: the state's, where the caller has it); {name: []}."""
        values = self.stage_values(self.view(data, info), info.stage)
        tcp_pos, tcp_quat = self.tcp_pose(data)
        episode = EpisodeContext(potential=info.potential, succeeded=info.succeeded,
                                 final=jnp.asarray(final))
        success = self.success(data, info) if success is None else success
        return self.reward(info.stage, values["progress"], tcp_pos, tcp_quat,
                           Grasps(pos=values["grasp_pos"], quat=values["grasp_quat"]),
                           success, episode)

    def _metric_template(self, data: mjx.Data, info: StagedInfo) -> dict[str, jax.Array]:
        """Zeros of every step metric; {name: []}."""
        names = (*self.reward_terms(data, info), "stage", "episode_success", "blowup")
        return {k: jnp.zeros((), jnp.float32) for k in names}

    def _observe(self, data: mjx.Data, info: StagedInfo) -> dict[str, jax.Array]:
        """proprio [14] (as `ArticulationEnv`'s); privileged [14]: the active stage's nearest
        grasp − TCP, its progress, the stage index as a fraction of the stages, v*, its goal
        point − the point the stage moves (its object's position), the rotation from the TCP
        to that grasp (axis-angle; a free object's yaw varies per instance, so its grasps'
        orientation is not implied by the rest); instruction [] int32 (0: one instruction);
        stage [] int32; with the camera the images of `_images`."""
        with jax.named_scope("observe"):
            tcp_pos, tcp_quat = self.tcp_pose(data)
            elapsed = info.step.astype(jnp.float32) / self.config.episode_steps
            view = self.view(data, info)
            values = self.stage_values(view, info.stage)
            grasp, grasp_quat = Grasps(pos=values["grasp_pos"],
                                       quat=values["grasp_quat"]).nearest(tcp_pos, tcp_quat)
            turn = tf.quat_to_axis_angle(tf.quat_mul(grasp_quat, tf.quat_conj(tcp_quat)))
            privileged = jnp.concatenate([
                grasp - tcp_pos, values["progress"][None],
                (info.stage.astype(jnp.float32) / self.num_stages)[None], values["v_star"],
                values["goal"] - values["position"], turn])
            obs = {"proprio": self.hand.proprio(data, elapsed), "privileged": privileged,
                   "instruction": jnp.zeros((), jnp.int32), "stage": info.stage}
            return {**obs, **self._images(data, info, self._camera_target(info, values["obj"]))}

    def _camera_target(self, info: StagedInfo, obj: jax.Array) -> jax.Array:
        """The camera's part index of stage object `obj` (the fixture's target part after the
        objects); [] int32."""
        if self.task.fixture is None:
            return obj
        part = len(self.task.objects) + self.task.fixture.blueprint.target(info.fixture_params)
        return jnp.where(obj == FIXTURE, part, obj)

    def _images(self, data: mjx.Data, info: StagedInfo, target: jax.Array
                ) -> dict[str, jax.Array]:
        """With the camera, depth [H, W] and seg [H, W] (object `target`, the active stage's,
        as the part), with the wrist camera also wrist_depth, wrist_seg; else none."""
        if self.camera is None:
            return {}
        model = info.fields.apply(self.mjx_model)
        front = self.camera.render(model, data, target)
        images = {"depth": front["depth"], "seg": front["seg"]}
        if self.wrist_camera is not None:
            wrist = self.wrist_camera.render(model, data, target)
            images.update(wrist_depth=wrist["depth"], wrist_seg=wrist["seg"])
        return images

    def episode_layout(self, info: StagedInfo) -> Layout:
        """The layout of one episode's objects and fixture (for its MJCF:
        `scene.instance_xml`)."""
        layouts = [o.layout(p) for o, p in zip(self.task.objects, info.params, strict=True)]
        if self.task.fixture is not None:
            layouts.append(self.task.fixture.blueprint.layout(info.fixture_params))
        return mjcf.merge_layouts(layouts)

    @property
    def observation_size(self) -> dict[str, tuple[int, ...]]:
        """Shape of every observation entry (via jax.eval_shape, nothing is run)."""
        obs = jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs
        return {k: v.shape for k, v in obs.items()}

    @property
    def action_size(self) -> int:
        return ACTION_SIZE
