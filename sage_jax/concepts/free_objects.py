"""Free rigid objects as concepts: cube, can, bowl, stapler.

A free object has structural parameters P_s (its sizes) and a grasp set in its own frame; its
kinematic state P_k is its 6-D pose, the free joint's qpos (position [3], quaternion [4]).
Object frame: origin at the centre of the bottom face, z up, +x pointing away from the robot.
Grasps are side grasps as the gripper can reach them (its pitch stops short of a top-down
approach): approach along the object's +x, fingers closing along its y, at `grasp_height`
above the bottom; the gripper's jaws open to 9 cm, so every graspable width stays under 8 cm.
Only boxes are used (MJX collides and ray-casts them; it does neither for cylinders), and the
objects rest on a fixed table (`TABLE`: the TCP cannot go below 5 cm above the floor).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from sage_jax.concepts import transforms as tf
from sage_jax.concepts.assets import GeomPose, Grasps, geom_pose
from sage_jax.concepts.blueprints import BodyPose, Layout, Params, RangeTree, sample_params

# The table's top face: centre (x, y), half extents and the height of its top.
TABLE = {"x": 0.5, "y": 0.0, "half_x": 0.3, "half_y": 0.45, "top": 0.12}
# Where objects are placed on the table (world x, y in metres; yaw in radians).
PLACEMENT = {"x": (0.36, 0.5), "y": (-0.15, 0.15), "yaw": (-0.4, 0.4)}
# The solver a scene with free objects needs: at the articulated tasks' 2 iterations a pinched
# box is squeezed out of the jaws (tests/sim/test_free_objects.py); 4 hold it.
SOLVER = {"solver_iterations": 4, "ls_iterations": 6}
_H = math.sqrt(0.5)
# TCP orientations of a side grasp: approach +x, fingers closing along ±y (Rx(∓π/2)).
_SIDE_GRASP_QUATS = ((_H, -_H, 0.0, 0.0), (_H, _H, 0.0, 0.0))


@dataclasses.dataclass(frozen=True, eq=False)
class FreeObject:
    """A free object's blueprint: `param_ranges` (group -> name -> (lo, hi)) with its sizes
    under "size" and its placement under "pose"; `geoms` and `grasps` in the object frame;
    `rgba` its colour (None: the scene's default); `bottom` the geoms that meet a support it
    is set on (None: all)."""

    name: str
    param_ranges: RangeTree
    rgba: tuple[float, float, float, float] | None = None
    bottom: tuple[str, ...] | None = None

    def with_sizes(self, name: str, **sizes: tuple[float, float]) -> FreeObject:
        """The same object named `name`, with the given "size" ranges replaced (m)."""
        ranges = {**self.param_ranges, "size": {**self.param_ranges["size"], **sizes}}
        return dataclasses.replace(self, name=name, param_ranges=ranges)

    def is_bottom(self, suffix: str) -> bool:
        """Whether geom `suffix` is one the object rests on when set on a support (`bottom`;
        None: every geom)."""
        return self.bottom is None or suffix in self.bottom

    def sample(self, key: jax.Array, ranges: RangeTree | None = None) -> Params:
        """One instance's free parameters, uniformly from `ranges` (default: the full ones)."""
        return sample_params(key, self.param_ranges if ranges is None else ranges)

    def geoms(self, p: Params) -> dict[str, GeomPose]:
        """The object's boxes in the object frame, by geom suffix."""
        raise NotImplementedError

    def grasp_height(self, p: Params) -> jax.Array:
        """Height of the grasp above the object's bottom; []."""
        raise NotImplementedError

    def grasp_depth(self, p: Params) -> jax.Array:
        """How far along +x past the object's near face the TCP sits in a grasp; []."""
        return 0.5 * self.extent(p)[0]

    def seat_height(self, p: Params) -> jax.Array:
        """Height above the bottom at which an object set on this one rests (its top); []."""
        return self.bounds(p)[1][2]

    def bounds(self, p: Params) -> tuple[jax.Array, jax.Array]:
        """The object's bounding box in the object frame: lowest and highest corner [3], [3]."""
        lo = jnp.stack([g.pos - g.size for g in self.geoms(p).values()]).min(axis=0)
        hi = jnp.stack([g.pos + g.size for g in self.geoms(p).values()]).max(axis=0)
        return lo, hi

    def extent(self, p: Params) -> jax.Array:
        """Half extents of the object's bounding box; [3]."""
        lo, hi = self.bounds(p)
        return 0.5 * (hi - lo)

    def grasps(self, p: Params) -> Grasps:
        """G_set in the object frame: the side grasps from the near (−x) face, centred on the
        object's y; [2, 3], [2, 4]."""
        near = self.bounds(p)[0][0]
        pos = jnp.stack([near + self.grasp_depth(p), 0.0 * near, self.grasp_height(p)])
        return Grasps(pos=jnp.stack([pos, pos]),
                      quat=jnp.asarray(_SIDE_GRASP_QUATS, jnp.float32))

    def rest_pose(self, p: Params) -> BodyPose:
        """The world pose of the object standing on the table at its sampled placement."""
        pose = p["pose"]
        return BodyPose(pos=jnp.stack([pose["x"], pose["y"], 0.0 * pose["x"] + TABLE["top"]]),
                        quat=tf.yaw_quat(pose["yaw"]))

    def layout(self, p: Params) -> Layout:
        """The template elements of this object (body `<name>`, geoms `<name>_<suffix>`)."""
        return Layout(bodies={self.name: self.rest_pose(p)},
                      geoms={f"{self.name}_{k}": g for k, g in self.geoms(p).items()},
                      joints={})

    def world_grasps(self, p: Params, pos: jax.Array, quat: jax.Array) -> Grasps:
        """G_set in the world frame with the object at pose (pos [3], quat [4])."""
        return self.grasps(p).transform(pos, quat)


def _box(center, half) -> GeomPose:
    return geom_pose(jnp.stack(center), jnp.stack(half))


def _placement() -> dict[str, tuple[float, float]]:
    return dict(PLACEMENT)


@dataclasses.dataclass(frozen=True, eq=False)
class Cube(FreeObject):
    """A cube of edge `size.edge`, grasped at half its height."""

    name: str = "cube"
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "size": {"edge": (0.035, 0.06)}, "pose": _placement()})

    def geoms(self, p):
        h = 0.5 * p["size"]["edge"]
        return {"box": _box([0.0 * h, 0.0 * h, h], [h, h, h])}

    def grasp_height(self, p):
        return 0.5 * p["size"]["edge"]


@dataclasses.dataclass(frozen=True, eq=False)
class Can(FreeObject):
    """A can-like upright box (square section of half width `size.radius`, `size.height`
    tall), grasped at 60 % of its height."""

    name: str = "can"
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "size": {"radius": (0.02, 0.032), "height": (0.09, 0.13)}, "pose": _placement()})

    def geoms(self, p):
        r, hh = p["size"]["radius"], 0.5 * p["size"]["height"]
        return {"body": _box([0.0 * r, 0.0 * r, hh], [r, r, hh])}

    def grasp_height(self, p):
        return 0.6 * p["size"]["height"]


@dataclasses.dataclass(frozen=True, eq=False)
class Bowl(FreeObject):
    """A square bowl: a base and four walls (a convex shell set) of outer half width
    `size.half_width`, `size.height` tall; grasped across its outer walls at 45 % of its
    height. Set on a support it meets it with its base alone (`bottom`)."""

    name: str = "bowl"
    bottom: tuple[str, ...] | None = ("base",)
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "size": {"half_width": (0.028, 0.036), "height": (0.035, 0.05), "wall": (0.009, 0.012)},
        "pose": _placement()})

    def geoms(self, p):
        s = p["size"]
        w, h, t = s["half_width"], s["height"], s["wall"]
        zero, hh = 0.0 * w, 0.5 * h
        return {
            "base": _box([zero, zero, 0.5 * t], [w, w, 0.5 * t]),
            "wall_near": _box([-w + 0.5 * t, zero, hh], [0.5 * t, w, hh]),
            "wall_far": _box([w - 0.5 * t, zero, hh], [0.5 * t, w, hh]),
            "wall_left": _box([zero, -w + 0.5 * t, hh], [w - t, 0.5 * t, hh]),
            "wall_right": _box([zero, w - 0.5 * t, hh], [w - t, 0.5 * t, hh]),
        }

    def grasp_height(self, p):
        return 0.45 * p["size"]["height"]

    def seat_height(self, p):
        """An object set in the bowl rests on its base."""
        return p["size"]["wall"]


@dataclasses.dataclass(frozen=True, eq=False)
class Stapler(FreeObject):
    """A stapler-like pair of boxes: a base `size.length` long (along x) and `size.width`
    wide, and a slightly shorter arm on top; grasped across its width near the near end."""

    name: str = "stapler"
    param_ranges: RangeTree = dataclasses.field(default_factory=lambda: {
        "size": {"length": (0.11, 0.15), "width": (0.03, 0.042), "base": (0.012, 0.018),
                 "arm": (0.018, 0.026)}, "pose": _placement()})

    def geoms(self, p):
        s = p["size"]
        hl, hw, zero = 0.5 * s["length"], 0.5 * s["width"], 0.0 * s["length"]
        return {
            "base": _box([zero, zero, 0.5 * s["base"]], [hl, hw, 0.5 * s["base"]]),
            "arm": _box([0.1 * hl, zero, s["base"] + 0.5 * s["arm"]],
                        [0.9 * hl, 0.9 * hw, 0.5 * s["arm"]]),
        }

    def grasp_height(self, p):
        s = p["size"]
        return 0.5 * (s["base"] + s["arm"])

    def grasp_depth(self, p):
        return 0.035 + 0.0 * p["size"]["length"]


FREE_OBJECTS: dict[str, FreeObject] = {o.name: o for o in (Cube(), Can(), Bowl(), Stapler())}

# Named colours of objects an instruction tells apart.
COLOURS = {"green": (0.2, 0.7, 0.3, 1.0), "red": (0.8, 0.2, 0.2, 1.0),
           "blue": (0.2, 0.35, 0.85, 1.0), "yellow": (0.9, 0.8, 0.2, 1.0),
           "purple": (0.55, 0.3, 0.7, 1.0)}


def coloured_cube(colour: str, edge: tuple[float, float] | None = None) -> Cube:
    """A cube named `<colour>_cube` in one of `COLOURS`, its edge drawn from `edge` (m; None:
    `Cube`'s range)."""
    if colour not in COLOURS:
        raise ValueError(f"colour '{colour}' unknown; allowed: {sorted(COLOURS)}")
    cube = Cube(name=f"{colour}_cube", rgba=COLOURS[colour])
    return cube if edge is None else cube.with_sizes(cube.name, edge=edge)
