"""The task registry: `make(name, **overrides)` builds a task's env with its concept reward,
`names()` lists them: one articulated part to move (`TASKS`) or stages on free objects
(`STAGED_TASKS`)."""

from __future__ import annotations

import dataclasses
import re
from typing import Any

from sage_jax.concepts import library
from sage_jax.concepts.free_objects import FREE_OBJECTS, coloured_cube
from sage_jax.guidance.rewards import ConceptReward, RewardConfig, StagedReward
from sage_jax.sim import mjcf, urdf
from sage_jax.sim.env import ArticulationEnv, EnvConfig, Task
from sage_jax.sim.staged import StagedEnv, StagedTask
from sage_jax.sim.stages import (
    FIXTURE,
    MOUTH,
    Articulate,
    Carry,
    DrawerFixture,
    Lift,
    MicrowaveFixture,
    Place,
)


def _task(name: str, concept: str, instructions: str | tuple[str, ...], goal_sign: float = 1.0,
          init_fraction: tuple[float, float] = (0.0, 0.05), params: dict | None = None) -> Task:
    instructions = (instructions,) if isinstance(instructions, str) else instructions
    return Task(name, library.get(concept), instructions, goal_sign, init_fraction, params or {})


_CABINET_PARTS = ("open the upper drawer", "open the lower drawer", "open the cabinet door")
_WARDROBE_PARTS = ("open the left door", "open the right door", "open the bottom drawer")


TASKS: dict[str, Task] = {t.name: t for t in (
    _task("drawer", "prismatic_drawer", "open the drawer"),
    _task("drawer_close", "prismatic_drawer", "close the drawer", goal_sign=-1.0,
          init_fraction=(0.8, 1.0)),
    _task("door", "revolute_door", "open the door"),
    _task("microwave", "microwave", "open the microwave"),
    _task("laptop", "laptop", "open the laptop lid"),
    _task("faucet", "faucet", "turn the faucet lever"),
    _task("kitchen_pot", "kitchen_pot", "lift the pot lid"),
    _task("bucket", "bucket", "swing up the bucket handle"),
    _task("window", "sliding_window", "raise the window sash"),
    _task("kettle", "kettle", "lift the kettle lid"),
    _task("storage_furniture", "storage_furniture", _CABINET_PARTS),
    # The cabinet with its target fixed to one part (`target.part`: 0, 1, 2), one task each.
    *(_task(f"storage_furniture_{part}", "storage_furniture", _CABINET_PARTS,
            params={"target": {"part": float(i)}})
      for i, part in enumerate(("upper_drawer", "lower_drawer", "door"))),
    # Held out from every choice made on storage_furniture (GRPO's `balance_parts`): two
    # doors and a drawer.
    _task("wardrobe", "wardrobe", _WARDROBE_PARTS),
)}


_CUBE, _CAN, _BOWL = FREE_OBJECTS["cube"], FREE_OBJECTS["can"], FREE_OBJECTS["bowl"]
_STAPLER = FREE_OBJECTS["stapler"]
# The stacked bowl at the wider end of the bowl's range: below 3.1 cm half width the pinch
# twisted it out of the fingers in 6 of the expert's 7 failures out of 64.
_SMALL_BOWL = _BOWL.with_sizes("bowl", half_width=(0.031, 0.036))
# A bowl the small one fits into at any yaw within 1.4 cm of its centre: inner half width
# ≥ 6.5 cm against the small one's corner at ≤ 5.1 cm. Set down there, the small bowl's walls
# never reach the large one's, so only its base meets it (`FreeObject.bottom`).
_LARGE_BOWL = _BOWL.with_sizes("large_bowl", half_width=(0.075, 0.085), height=(0.04, 0.05),
                               wall=(0.008, 0.01))
# The kitchen pot's open tub (the paper's task puts the cube into a pot without its lid): a
# static support 9–12 cm tall whose inner half width (≥ 8 cm) takes the cube at any yaw.
_POT = _BOWL.with_sizes("pot", half_width=(0.095, 0.115), height=(0.09, 0.12),
                        wall=(0.008, 0.012))


def _into_fixture(fraction: float) -> tuple:
    """Open the fixture's part to `fraction` of its range, then lift object 0 5 cm off the
    fixture's top, carry it to 2 cm of the receptacle and set it there (within 6 cm), from as
    high as 30 cm above."""
    return (Articulate(fraction=fraction), Lift(0, height=0.05),
            Carry(0, near=FIXTURE, within=0.02),
            Place(0, near=FIXTURE, within=0.06, height=0.3, onto=True))


def _onto_support(height: float, carry_within: float, place_within: float) -> tuple:
    """Lift object 0 `height` m (over the support's walls), carry it to `carry_within` of
    object 1's centre (a support) and set it on its seat within `place_within`, from that
    height."""
    return (Lift(0, height=height), Carry(0, near=1, within=carry_within),
            Place(0, near=1, within=place_within, height=height, onto=True))


_DISTRACTORS = tuple(coloured_cube(c, edge=(0.035, 0.05)) for c in ("red", "blue", "yellow",
                                                                    "purple"))
STAGED_TASKS: dict[str, StagedTask] = {t.name: t for t in (
    StagedTask("pick_can", (_CAN,), (Lift(0, height=0.08),), "pick up the can"),
    # The can stands behind the cube, so the cube is carried along its grasp's approach (the
    # fingers, closing across it, do not lead); carried to 9 cm of the can, set down in 11.
    StagedTask("move_near", (_CUBE, _CAN),
               (Lift(0), Carry(0, near=1, within=0.09), Place(0, near=1, within=0.11)),
               "move the cube near the can",
               placements={"cube": {"x": (0.32, 0.37), "y": (-0.05, 0.05)},
                           "can": {"x": (0.5, 0.56), "y": (-0.05, 0.05)}}),
    # Four distractor cubes of other colours in a row behind the green one, 12 cm apart; no
    # stage reads them, so they are static bodies that collide with nothing.
    StagedTask("pick_green_among_distractors", (coloured_cube("green"), *_DISTRACTORS),
               (Lift(0, height=0.08),), "pick up the green cube",
               placements={"green_cube": {"x": (0.33, 0.38), "y": (-0.12, 0.12)},
                           **{d.name: {"x": (0.5, 0.55), "y": (y - 0.015, y + 0.015)}
                              for d, y in zip(_DISTRACTORS, (-0.18, -0.06, 0.06, 0.18),
                                              strict=True)}}),
    # The large bowl is a static support the small one is lifted 12 cm over (its walls are 4–5
    # cm tall and the carried bowl swings about the fingers' axis), carried to within 1.2 cm
    # of its centre and set down on its base within 1.4 cm.
    StagedTask("stack_bowls", (_SMALL_BOWL, _LARGE_BOWL), _onto_support(0.12, 0.012, 0.014),
               "put the small bowl into the large bowl",
               placements={"bowl": {"x": (0.32, 0.36), "y": (-0.05, 0.05)},
                           "large_bowl": {"x": (0.53, 0.57), "y": (-0.05, 0.05)}},
               supports=(1,)),
    # The paper's real-world "put the cube into the pot": lifted 17 cm (over the pot's walls,
    # at most 12 cm tall), carried to 2 cm of the pot's centre and set on its base within 4 cm.
    StagedTask("cube_to_pot", (_CUBE, _POT), _onto_support(0.17, 0.02, 0.04),
               "put the cube into the pot",
               placements={"cube": {"x": (0.3, 0.34), "y": (-0.05, 0.05)},
                           "pot": {"x": (0.55, 0.6), "y": (-0.05, 0.05)}},
               supports=(1,)),
    # SimplerEnv's "open the top drawer and place the object into it": the drawer opened to
    # 70 % of its stroke, the cube taken from the cabinet's top, carried over the drawer's
    # open part and set on its floor. The cabinet stands low and faces the hand.
    StagedTask("drawer_place", (_CUBE,), _into_fixture(0.7),
               "open the drawer and put the cube into it",
               placements={"cube": {"x": (0.05, 0.08), "y": (-0.06, 0.06), "yaw": (-0.3, 0.3)}},
               fixture=DrawerFixture(library.get("prismatic_drawer"), overrides={
                   "carcass": {"width": (0.35, 0.5), "height": (0.16, 0.2),
                               "depth": (0.35, 0.45)},
                   "pose": {"x": (0.4, 0.46), "y": (-0.05, 0.05), "z": (0.12, 0.13),
                            "yaw": (-0.2, 0.2)}}),
               on_fixture=(0,), episode_steps=150),
    # The paper's real-world "put the stapler into the lower drawer": a storage cabinet's
    # lower drawer pulled out to 90 % of a long stroke (the stapler is up to 15 cm long), the
    # stapler taken from the cabinet's top, lengthwise, and set on the drawer's floor.
    StagedTask("stapler_to_drawer", (_STAPLER,), _into_fixture(0.9),
               "put the stapler into the lower drawer",
               placements={"stapler": {"x": (0.1, 0.12), "y": (-0.06, 0.06),
                                       "yaw": (-0.15, 0.15)}},
               fixture=DrawerFixture(library.get("storage_furniture"), part=1, overrides={
                   "carcass": {"width": (0.42, 0.5), "height": (0.4, 0.44)},
                   "joint": {"slide": (0.22, 0.26)}, "target": {"part": (1.0, 1.99)},
                   "pose": {"x": (0.4, 0.46), "y": (-0.05, 0.05), "z": (0.12, 0.13),
                            "yaw": (-0.2, 0.2)}}),
               on_fixture=(0,), episode_steps=180),
    # The paper's real-world "put the bowl into the microwave": the microwave on the table,
    # its door opened to 85 % of its swing; the bowl, in front of the control panel's side
    # (clear of the door's sweep), lifted 5 cm, carried to the microwave's mouth, in to 2 cm
    # of its floor's centre and set there within 5 cm.
    StagedTask("bowl_to_microwave", (_SMALL_BOWL,),
               (Articulate(fraction=0.85), Lift(0, height=0.05),
                Carry(0, near=MOUTH, within=0.02), Carry(0, near=FIXTURE, within=0.02),
                Place(0, near=FIXTURE, within=0.05, height=0.05, onto=True)),
               "put the bowl into the microwave",
               placements={"bowl": {"x": (0.24, 0.28), "y": (-0.27, -0.23), "yaw": (-0.15, 0.15)}},
               fixture=MicrowaveFixture(library.get("microwave"), overrides={
                   "pose": {"x": (0.36, 0.4), "y": (0.05, 0.1), "z": 0.12,
                            "yaw": (-0.1, 0.1)}}),
               episode_steps=300),
)}


class TaskError(ValueError):
    """An unknown task or override."""


URDF_PREFIX = "urdf:"


def names() -> list[str]:
    """Registered task names."""
    return sorted({**TASKS, **STAGED_TASKS})


def make(name: str, params: dict | None = None, reward: dict | RewardConfig | None = None,
         tracking: bool = False, **overrides: Any) -> ArticulationEnv | StagedEnv:
    """The env of task `name`.

    `params`: group -> name -> value or (lo, hi), narrowing the object's free-parameter ranges;
    `reward`: RewardConfig fields; `tracking`: log the guide's P_k^t error (a concept expert
    tracks it); other keyword arguments: EnvConfig fields. `urdf:<folder>` names an imported
    PartNet-Mobility style folder (`make_urdf`'s defaults).
    """
    if name.startswith(URDF_PREFIX):
        return make_urdf(name[len(URDF_PREFIX):], params=params, reward=reward,
                         tracking=tracking, **overrides)
    if name in STAGED_TASKS:
        return _staged_env(STAGED_TASKS[name], params, reward, tracking, overrides)
    if name not in TASKS:
        raise TaskError(f"unknown task '{name}'; allowed: {names()} or {URDF_PREFIX}<folder>")
    return _env(TASKS[name], params, reward, tracking, overrides)


def make_urdf(folder: str, instruction: str = "open the part", goal_sign: float = 1.0,
              options: urdf.ImportOptions | None = None, params: dict | None = None,
              reward: dict | RewardConfig | None = None, tracking: bool = False,
              **overrides: Any) -> ArticulationEnv:
    """The env of an imported PartNet-Mobility style folder (see `sage_jax.sim.urdf`); the
    other arguments are as for `make`."""
    blueprint = urdf.load(folder, options)
    task = Task(blueprint.name, blueprint, (instruction,), goal_sign, (0.0, 0.05))
    try:
        return _env(task, params, reward, tracking, overrides)
    except mjcf.MjcfError as e:  # MuJoCo's compiler refusing the imported geometry
        hull = re.search(r"mesh '(hull_\d+)'", str(e))
        source = blueprint.hull_sources.get(hull.group(1)) if hull else None
        raise urdf.UrdfError(f"{source or folder}: MuJoCo refused the imported object: "
                             f"{str(e).splitlines()[0]}") from e


def _env_config(task_name: str, overrides: dict[str, Any]) -> EnvConfig:
    """The EnvConfig of `overrides` (unknown names raise TaskError)."""
    allowed = {f.name for f in dataclasses.fields(EnvConfig)}
    unknown = sorted(set(overrides) - allowed)
    if unknown:
        raise TaskError(f"unknown env setting(s) {unknown} for task '{task_name}'; allowed: "
                        f"{sorted(allowed)}")
    return EnvConfig(**overrides)


def _reward_config(reward: dict | RewardConfig | None) -> RewardConfig:
    """RewardConfig of a dict of its fields (unknown names raise TaskError)."""
    if isinstance(reward, dict):
        reward_fields = {f.name for f in dataclasses.fields(RewardConfig)}
        bad = sorted(set(reward) - reward_fields)
        if bad:
            raise TaskError(f"unknown reward setting(s) {bad}; allowed: {sorted(reward_fields)}")
        return RewardConfig(**reward)
    return reward or RewardConfig()


def _env(task: Task, params: dict | None, reward: dict | RewardConfig | None, tracking: bool,
         overrides: dict[str, Any]) -> ArticulationEnv:
    """The env of `task` with its settings checked."""
    config = _env_config(task.name, overrides)
    reward_fn = ConceptReward(task.blueprint, task.goal_sign, _reward_config(reward), tracking)
    ranges = task.blueprint.narrow(_with_task_params(task, params or {}))
    return ArticulationEnv(task, reward_fn, config, ranges)


def _with_task_params(task: Task, params: dict) -> dict:
    """The task's own narrowing with `params` added (TaskError on a key the task fixes)."""
    fixed = sorted(f"{g}.{n}" for g, group in params.items() for n in group
                   if n in task.params.get(g, {}))
    if fixed:
        raise TaskError(f"task '{task.name}' fixes {', '.join(fixed)} itself; leave "
                        f"{'it' if len(fixed) == 1 else 'them'} out of params")
    groups = set(task.params) | set(params)
    return {g: {**task.params.get(g, {}), **params.get(g, {})} for g in groups}


def _staged_env(task: StagedTask, params: dict | None, reward: dict | RewardConfig | None,
                tracking: bool, overrides: dict[str, Any]) -> StagedEnv:
    """The env of a staged task with its settings checked; object parameter narrowing and the
    concept expert's tracking are for articulated parts only."""
    if params:
        raise TaskError(f"task '{task.name}' is staged on free objects: params narrowing "
                        "applies to articulated parts only")
    if tracking:
        raise TaskError(f"task '{task.name}' is staged on free objects: the concept expert "
                        "(sage.expert) estimates articulated parts only")
    config = _env_config(task.name, overrides)
    return StagedEnv(task, StagedReward(len(task.stages), _reward_config(reward)), config)
