"""The stages of a staged task (`sim/staged.py`) and the fixtures they may act on.

A stage is on one of the task's objects and reads one env's `ObjectsView`: a progress
coordinate (its ΔP_k, a fraction that is 1 at the stage's goal), a direction v* for what it
moves, a goal point and a test.

- `Lift(obj, height)`: grasp the object and raise it `height` m; P_k its rise, v* up;
  done when it is that high and held.
- `Carry(obj, near, within)`: carry it, held, until its centre is within `within` m of
  object `near`'s (horizontally); P_k the fall of that distance from the episode's start,
  v* toward `near`.
- `Place(obj, near, within, height, onto)`: set it down (P_k its descent from `height`, v*
  down) and let go; done when it rests on the table (`onto`: on `near`, a support such as a
  bowl to stack into), is no longer held and is still within `within` of `near`.
- `Articulate(fraction)`: open the task's fixture (an articulated object, `Fixture`) to
  `fraction` of its part's range; P_k the joint's fraction of the range, v* the part's.

A stage reads a task's fixture as two objects: `FIXTURE`, its receptacle, the point an object
set into it rests at (`Carry`/`Place` with `near=FIXTURE`), and `MOUTH`, the point in front of
its opening that an object is carried to before it goes in (`Carry` with `near=MOUTH`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import jax
import jax.numpy as jnp

from sage_jax.concepts import transforms as tf
from sage_jax.concepts.assets import Grasps
from sage_jax.concepts.blueprints import (
    Blueprint,
    KinematicParams,
    Params,
    RangeTree,
    StructuralParams,
)
from sage_jax.concepts.free_objects import TABLE
from sage_jax.types import PyTreeNode

UP = (0.0, 0.0, 1.0)
# A fixture's mouth by default: this far above its receptacle (m).
MOUTH_HEIGHT = 0.1
# An object rests on the table when its bottom is within this of the table's top (m).
REST_TOLERANCE = 0.01
# A stage's object indices for the task's fixture: its receptacle, the last row of an
# `ObjectsView`, and its mouth, the row before.
FIXTURE = -1
MOUTH = -2


class FixtureView(PyTreeNode):
    """What stages read of a task's fixture: its part's joint position as a fraction of the
    range, signed toward the goal [], the range's length [], v* at the part's first grasp [3],
    its world grasps [K, 3], [K, 4] and the world bounding box of its geoms, lowest and highest
    corner [3], [3]."""

    fraction: jax.Array
    span: jax.Array
    v_star: jax.Array
    grasps: Grasps
    part_lo: jax.Array
    part_hi: jax.Array


class ObjectsView(PyTreeNode):
    """What stages read of one env: each object's position [n, 3] (its bottom's centre) and
    quaternion [n, 4], its position at the episode's start [n, 3], its world grasps
    [n, K, 3], [n, K, 4], whether the gripper holds it [n] and the height above its bottom
    at which an object set on it rests [n]. With a fixture, the rows of pos, quat, start,
    held and seat have two more, last: its mouth (`MOUTH`) and its receptacle (`FIXTURE`;
    at the start, where each is once `Articulate` is done; held: whether the part is); and
    `fixture` is its view."""

    pos: jax.Array
    quat: jax.Array
    start: jax.Array
    grasps: Grasps
    held: jax.Array
    seat: jax.Array
    fixture: FixtureView | None = None


def _flat_distance(a: jax.Array, b: jax.Array) -> jax.Array:
    """Horizontal distance between two points [3], [3]; []."""
    return jnp.linalg.norm(a[:2] - b[:2])


@dataclasses.dataclass(frozen=True)
class Stage:
    """A stage on object `obj` (an index into the task's objects); each reads one env's
    `ObjectsView`: its progress [] (1 at the goal), v* [3], goal point [3] and test []."""

    obj: int

    def progress(self, v: ObjectsView) -> jax.Array:
        raise NotImplementedError

    def direction(self, v: ObjectsView) -> jax.Array:
        raise NotImplementedError

    def goal(self, v: ObjectsView) -> jax.Array:
        raise NotImplementedError

    def done(self, v: ObjectsView) -> jax.Array:
        raise NotImplementedError

    def releases(self, v: ObjectsView) -> jax.Array:
        """Whether the fingers should open (the stage lets its object go); []."""
        return jnp.zeros((), bool)

    def grasps(self, v: ObjectsView) -> Grasps:
        """The world grasps of what the stage moves; [K, 3], [K, 4]."""
        return Grasps(pos=v.grasps.pos[self.obj], quat=v.grasps.quat[self.obj])

    def position(self, v: ObjectsView) -> jax.Array:
        """The point the stage moves toward its goal; [3]."""
        return v.pos[self.obj]

    @property
    def objects(self) -> tuple[int, ...]:
        """The indices of the objects this stage reads."""
        return (self.obj,)


@dataclasses.dataclass(frozen=True)
class Lift(Stage):
    """Grasp object `obj` and raise it `height` m."""

    height: float = 0.08

    def progress(self, v: ObjectsView) -> jax.Array:
        return (v.pos[self.obj, 2] - v.start[self.obj, 2]) / self.height

    def direction(self, v: ObjectsView) -> jax.Array:
        return jnp.asarray(UP, jnp.float32)

    def goal(self, v: ObjectsView) -> jax.Array:
        return v.start[self.obj] + jnp.asarray(UP) * self.height

    def done(self, v: ObjectsView) -> jax.Array:
        return (self.progress(v) >= 1.0) & v.held[self.obj]


@dataclasses.dataclass(frozen=True)
class Carry(Stage):
    """Carry object `obj`, held, until its centre is within `within` m of object `near`'s."""

    near: int
    within: float = 0.09

    @property
    def objects(self) -> tuple[int, ...]:
        return (self.obj, self.near)

    def progress(self, v: ObjectsView) -> jax.Array:
        d0 = _flat_distance(v.start[self.obj], v.start[self.near])
        d = _flat_distance(v.pos[self.obj], v.pos[self.near])
        return (d0 - d) / jnp.maximum(d0 - self.within, 1e-3)

    def direction(self, v: ObjectsView) -> jax.Array:
        to = (v.pos[self.near] - v.pos[self.obj]).at[2].set(0.0)
        return to / jnp.maximum(jnp.linalg.norm(to), 1e-6)

    def goal(self, v: ObjectsView) -> jax.Array:
        return v.pos[self.near].at[2].set(v.pos[self.obj, 2])

    def done(self, v: ObjectsView) -> jax.Array:
        near = _flat_distance(v.pos[self.obj], v.pos[self.near]) <= self.within
        return near & v.held[self.obj]


@dataclasses.dataclass(frozen=True)
class Place(Stage):
    """Set object `obj` down from `height` m and let go, within `within` m of object `near`:
    on the table, or with `onto` on `near` itself."""

    near: int
    within: float = 0.09
    height: float = 0.08
    onto: bool = False

    @property
    def objects(self) -> tuple[int, ...]:
        return (self.obj, self.near)

    def level(self, v: ObjectsView) -> jax.Array:
        """The height the object's bottom rests at once set down; []."""
        if self.onto:
            return v.pos[self.near, 2] + v.seat[self.near]
        return jnp.asarray(TABLE["top"], jnp.float32)

    def progress(self, v: ObjectsView) -> jax.Array:
        return 1.0 - (v.pos[self.obj, 2] - self.level(v)) / self.height

    def goal(self, v: ObjectsView) -> jax.Array:
        """Straight below the object; with `onto`, on `near`'s seat at its centre."""
        below = v.pos[self.near] if self.onto else v.pos[self.obj]
        return below.at[2].set(self.level(v))

    def direction(self, v: ObjectsView) -> jax.Array:
        """Down, or with `onto` toward the goal (the descent corrects a drift off centre)."""
        if not self.onto:
            return -jnp.asarray(UP, jnp.float32)
        to = self.goal(v) - v.pos[self.obj]
        return to / jnp.maximum(jnp.linalg.norm(to), 1e-6)

    def resting(self, v: ObjectsView) -> jax.Array:
        return v.pos[self.obj, 2] - self.level(v) < REST_TOLERANCE

    def done(self, v: ObjectsView) -> jax.Array:
        near = _flat_distance(v.pos[self.obj], v.pos[self.near]) <= self.within
        return self.resting(v) & ~v.held[self.obj] & near

    def releases(self, v: ObjectsView) -> jax.Array:
        """Whether the object is down and the fingers should open; []."""
        return self.resting(v)


@dataclasses.dataclass(frozen=True)
class Articulate(Stage):
    """Move the fixture's part to `fraction` of its range (toward the goal) and let it go."""

    obj: int = FIXTURE
    fraction: float = 0.7

    def progress(self, v: ObjectsView) -> jax.Array:
        return v.fixture.fraction / self.fraction

    def direction(self, v: ObjectsView) -> jax.Array:
        return v.fixture.v_star

    def position(self, v: ObjectsView) -> jax.Array:
        """The part's first grasp."""
        return v.fixture.grasps.pos[0]

    def goal(self, v: ObjectsView) -> jax.Array:
        """The first grasp once the part is there (along v*: exact for a slide)."""
        left = (self.fraction - v.fixture.fraction) * v.fixture.span
        return self.position(v) + left * v.fixture.v_star

    def grasps(self, v: ObjectsView) -> Grasps:
        return v.fixture.grasps

    def done(self, v: ObjectsView) -> jax.Array:
        return v.fixture.fraction >= self.fraction

    def releases(self, v: ObjectsView) -> jax.Array:
        return self.done(v)


@dataclasses.dataclass(frozen=True)
class Fixture:
    """An articulated object of a staged task: a concept's `blueprint` with its parameter
    ranges narrowed by `overrides` (as `Blueprint.narrow` takes them), its part `part` (an
    index into the blueprint's parts; the overrides must make it the target) moved toward
    `goal_sign`. It stands in the table's place unless `on_table`."""

    blueprint: Blueprint
    overrides: Mapping[str, Mapping[str, object]] = dataclasses.field(default_factory=dict)
    goal_sign: float = 1.0
    part: int = 0

    @property
    def ranges(self) -> RangeTree:
        return self.blueprint.narrow(self.overrides)

    @property
    def supports(self) -> tuple[str, ...]:
        """Its geoms that free objects rest on or in."""
        return ()

    @property
    def on_table(self) -> bool:
        """Whether it stands on the table (the scene keeps the table) or in its place."""
        return False

    def fraction_of(self, p_s: StructuralParams, q: jax.Array) -> jax.Array:
        """The joint position q as a fraction of the part's range toward the goal; []."""
        lo, hi = p_s.joint_range[0], p_s.joint_range[1]
        return ((q - lo) if self.goal_sign > 0 else (hi - q)) / (hi - lo)

    def joint_at(self, p_s: StructuralParams, fraction: float) -> jax.Array:
        """The joint position `fraction` of the part's range toward the goal; []."""
        lo, hi = p_s.joint_range[0], p_s.joint_range[1]
        return lo + fraction * (hi - lo) if self.goal_sign > 0 else hi - fraction * (hi - lo)

    def part_bounds(self, p: Params, p_s: StructuralParams, q: jax.Array
                    ) -> tuple[jax.Array, jax.Array]:
        """The world bounding box of the part's geoms (its handle excluded), the part at q:
        lowest and highest corner [3], [3]."""
        pose = self.blueprint.part_pose(p_s, KinematicParams(q=q))
        signs = jnp.asarray([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)],
                            jnp.float32)
        corners = jnp.concatenate([
            g.pos + jax.vmap(lambda c, g=g: tf.quat_rotate(g.quat, c))(signs * g.size)
            for g in self.blueprint.part_specs(p)[self.part].geoms.values()])
        world = pose.pos + jax.vmap(lambda c: tf.quat_rotate(pose.quat, c))(corners)
        return world.min(axis=0), world.max(axis=0)

    def top(self, p: Params) -> jax.Array:
        """The height of its top face in the object frame (where objects start); []."""
        raise NotImplementedError

    def receptacle(self, p: Params, p_s: StructuralParams, q: jax.Array) -> jax.Array:
        """The world point an object set into the part rests at, the part at q; [3]."""
        raise NotImplementedError

    def mouth(self, p: Params, p_s: StructuralParams, q: jax.Array) -> jax.Array:
        """The world point an object is carried to before it goes in, the part at q: by
        default `MOUTH_HEIGHT` above the receptacle (an object goes in from above); [3]."""
        return self.receptacle(p, p_s, q) + jnp.asarray(UP) * MOUTH_HEIGHT


@dataclasses.dataclass(frozen=True)
class DrawerFixture(Fixture):
    """A cabinet with drawers (`PrismaticDrawer`, `StorageFurniture`), of which drawer `part`
    (an index into the blueprint's parts; the overrides must make it the target) is opened:
    objects start on the carcass's top and go into that drawer's box, on its floor midway
    along the part pulled out of the carcass."""

    @property
    def supports(self):
        name = self.blueprint.part_names[self.part]
        return ("carcass_top", *(f"{name}_{g}" for g in ("bottom", "left", "right", "back",
                                                          "front")))

    def top(self, p):
        return p["carcass"]["height"]

    def receptacle(self, p, p_s, q):
        name = self.blueprint.part_names[self.part]
        floor = self.blueprint.part_geoms(p, self.part)[f"{name}_bottom"]
        local = jnp.stack([0.5 * q, 0.0 * q, floor.pos[2] + floor.size[2]])
        part = self.blueprint.part_pose(p_s, KinematicParams(q=q))
        return part.pos + tf.quat_rotate(part.quat, local)


@dataclasses.dataclass(frozen=True)
class MicrowaveFixture(Fixture):
    """A microwave (`Microwave`) standing on the table, its door opened: objects go in
    through the front, from its mouth `mouth_distance` m in front of the opening's centre, and
    rest on the carcass's floor at the middle of the opening and of the depth."""

    mouth_distance: float = 0.12

    @property
    def supports(self):
        return ("carcass_bottom", "carcass_left", "carcass_right", "carcass_back")

    @property
    def on_table(self):
        return True

    def top(self, p):
        return p["carcass"]["height"]

    def _on_floor(self, p: Params, x: jax.Array) -> jax.Array:
        """The world point at depth `x` [] (object frame) on the floor's height, midway across
        the opening (beside the control panel); [3]."""
        c = p["carcass"]
        local = jnp.stack([x, 0.5 * c["panel"], c["wall"]])
        frame = self.blueprint.object_pose(p)
        return frame.pos + tf.quat_rotate(frame.quat, local)

    def receptacle(self, p, p_s, q):
        return self._on_floor(p, 0.5 * p["carcass"]["depth"])

    def mouth(self, p, p_s, q):
        return self._on_floor(p, -self.mouth_distance)
