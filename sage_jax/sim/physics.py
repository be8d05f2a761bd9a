"""One control step's physics, `substeps` steps of it, by either engine (`env.impl`; `auto`,
the default, takes `cpp` on a CPU backend and `jax` on an accelerator):

- `jax`: MJX's JAX implementation, `mjx.step` inside the caller's jit (any device; what the
  GPU runs);
- `cpp`: MuJoCo's C engine on the host, reached through one `jax.pure_callback` per control
  step for the whole batch and threaded by `mujoco.rollout`. Each env steps its own `MjModel`
  holding its episode's fields (`mjcf.ModelFields`), so the instance is the one MJX would step.
  MJX 4.2 builds a C-backed model (`put_model(impl="cpp")`) but its `step` refuses one, hence
  the callback. The C engine resolves contacts far faster than MJX-JAX on a CPU (full contacts
  in particular); the state crosses as float32, as MJX keeps it.

Only the fields `mjx.step` reads from the previous step cross the callback (time, qpos, qvel,
act, ctrl, qacc_warmstart); the poses of bodies, geoms and sites are then recomputed in JAX
(`mjx.kinematics`), so what the env and its cameras read is as after `mjx.step`. The model's
camera and light frames (`cam_xpos`, `light_xpos`, which the env's cameras do not read) and the
contact and constraint arrays are not carried back.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import threading
from collections.abc import Callable

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco import rollout as mj_rollout

from sage_jax.sim.mjcf import ModelFields

IMPLS = ("auto", "jax", "cpp")  # auto: cpp on a CPU backend, jax on an accelerator
PhysicsFn = Callable[[ModelFields, mjx.Data], mjx.Data]

# Broadphase bounds of a primitive geom, [6] (centre, half sizes) in its frame, from its size.
_AABB_HALF = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): lambda s: (s[0], s[0], s[0]),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): lambda s: (s[0], s[0], s[0] + s[1]),
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): lambda s: (s[0], s[1], s[2]),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): lambda s: (s[0], s[0], s[1]),
    int(mujoco.mjtGeom.mjGEOM_BOX): lambda s: (s[0], s[1], s[2]),
}


def state_parts() -> list[tuple[str, int]]:
    """The components of the state mujoco.rollout returns (mjSTATE_FULLPHYSICS) as (name,
    bit), in the order they are laid out: that of their bits."""
    full = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    bits = ((name[len("mjSTATE_"):], int(v)) for name, v in mujoco.mjtState.__members__.items()
            if name.startswith("mjSTATE_"))
    return sorted(((n, b) for n, b in bits if b & (b - 1) == 0 and b & full), key=lambda x: x[1])


def default_threads() -> int:
    """The CPUs this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def check_impl(impl: str) -> None:
    """ValueError naming `env.impl` and what is allowed, for an unknown engine."""
    if impl == "warp":
        raise ValueError("env.impl 'warp' is not available here: MuJoCo Warp is not wired to "
                         "the envs' per-instance model fields; allowed: " + ", ".join(IMPLS))
    if impl not in IMPLS:
        raise ValueError(f"env.impl '{impl}' unknown; allowed: {', '.join(IMPLS)}")


def resolve(impl: str) -> str:
    """The engine `impl` names on this process's default JAX backend (auto: the faster one)."""
    check_impl(impl)
    if impl != "auto":
        return impl
    return "cpp" if jax.default_backend() == "cpu" else "jax"


def mjx_substeps(model: mjx.Model, substeps: int) -> PhysicsFn:
    """`substeps` × mjx.step of the episode's model (`fields.apply(model)`), in JAX."""

    def run(fields: ModelFields, data: mjx.Data) -> mjx.Data:
        m = fields.apply(model)
        return jax.lax.fori_loop(0, substeps, lambda _, d: mjx.step(m, d), data)

    return run


def aabb_of(mj: mujoco.MjModel, geom_size: np.ndarray) -> np.ndarray:
    """geom_aabb [ngeom, 6] of `mj` with primitive geoms resized to `geom_size` [ngeom, 3]
    (meshes, planes and height fields keep theirs: their size does not set their bounds)."""
    aabb = mj.geom_aabb.copy()
    for g, kind in enumerate(mj.geom_type.tolist()):
        if kind in _AABB_HALF:
            aabb[g] = (0.0, 0.0, 0.0, *_AABB_HALF[kind](geom_size[g]))
    return aabb


def load_fields(model: mujoco.MjModel, fields: dict[str, np.ndarray]) -> None:
    """Write one env's fields ({name: [n, k]}) into its MjModel, with the geoms' bounds."""
    for name, value in fields.items():
        getattr(model, name)[...] = value
    model.geom_aabb[...] = aabb_of(model, model.geom_size)


class CEngine:
    """MuJoCo's C engine stepping a batch of envs on the host (`mujoco.rollout`'s thread
    pool), each env its own MjModel carrying its episode's fields."""

    def __init__(self, mj: mujoco.MjModel, substeps: int, threads: int | None = None):
        self.template = copy.deepcopy(mj)
        # The per-body bounding-volume trees are compiled for the nominal instance; each env's
        # geoms differ, so geom pairs are tested against their own (recomputed) bounds instead.
        self.template.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE
        self.substeps = substeps
        self.threads = threads or default_threads()
        self.pool = mj_rollout.Rollout(nthread=self.threads if self.threads > 1 else 0)
        self.datas = [mujoco.MjData(self.template) for _ in range(self.threads)]
        self.models: list[mujoco.MjModel] = []
        self.loaded: dict[str, np.ndarray] = {}
        self.lock = threading.Lock()
        sizes = {name: mujoco.mj_stateSize(mj, bit) for name, bit in state_parts()}
        starts = np.cumsum([0] + list(sizes.values()))
        self.slices = {p: slice(int(a), int(b))
                       for p, a, b in zip(sizes, starts, starts[1:], strict=False)}
        self.state_size = int(starts[-1])

    def models_for(self, fields: dict[str, np.ndarray]) -> list[mujoco.MjModel]:
        """One MjModel per env holding that env's fields ({name: [N, ...]}); only envs whose
        fields changed since the last call (a new episode) are written."""
        n = len(fields["body_pos"])
        while len(self.models) < n:
            self.models.append(copy.deepcopy(self.template))
        if not self.loaded or len(self.loaded["body_pos"]) != n:
            changed = np.ones(n, bool)
        else:
            changed = np.zeros(n, bool)
            for name, value in fields.items():
                changed |= np.any((value != self.loaded[name]).reshape(n, -1), axis=1)
        for i in np.flatnonzero(changed):
            load_fields(self.models[i], {name: value[i] for name, value in fields.items()})
        self.loaded = {name: value.copy() for name, value in fields.items()}
        return self.models[:n]

    def step(self, fields: dict[str, np.ndarray], time, qpos, qvel, act, ctrl, warmstart):
        """`substeps` C steps of every env from its state ([N] / [N, nq] / [N, nv] / [N, na] /
        [N, nu] / [N, nv]); the same fields after them (float64). An env that blows up (a
        non-finite state in, or MuJoCo's reset after an unstable step) comes back as NaN, as
        it would from mjx.step, so the env counts and resets it."""
        n = len(qpos)
        state = np.zeros((n, self.state_size))
        for part, value in (("TIME", time[:, None]), ("QPOS", qpos), ("QVEL", qvel),
                            ("ACT", act)):
            state[:, self.slices[part]] = value
        finite = lambda a: np.isfinite(a).all(axis=1)  # noqa: E731
        bad = ~(finite(state) & finite(ctrl) & finite(warmstart))
        # A blown-up env is stepped from the model's rest pose instead (and discarded).
        state[bad] = 0.0
        state[bad, self.slices["QPOS"]] = self.template.qpos0
        ctrl = np.where(bad[:, None], 0.0, ctrl)
        warmstart = np.where(bad[:, None], 0.0, warmstart)
        with self.lock:
            models = self.models_for(fields)
            out, _ = self.pool.rollout(models, self.datas, state, ctrl[:, None, :],
                                       control_spec=mujoco.mjtState.mjSTATE_CTRL,
                                       nstep=self.substeps, initial_warmstart=warmstart)
        h = self.template.opt.timestep
        qvel_of = lambda k: out[:, k, self.slices["QVEL"]]  # noqa: E731
        # The last substep's acceleration warm-starts the next call's solver, as mjx.step's
        # qacc_warmstart does: Δqvel / h of the last two substeps.
        after = (qvel_of(-1) - qvel_of(-2)) / h if self.substeps > 1 else warmstart
        last = out[:, -1].copy()
        # MuJoCo resets an env whose state turned unstable, which sets its clock back.
        bad |= last[:, self.slices["TIME"]][:, 0] < time + (self.substeps - 0.5) * h
        last[bad], after[bad] = np.nan, np.nan
        return (last[:, self.slices["TIME"]][:, 0], last[:, self.slices["QPOS"]],
                last[:, self.slices["QVEL"]], last[:, self.slices["ACT"]], after)


def c_substeps(engine: CEngine, model: mjx.Model) -> PhysicsFn:
    """`engine`'s C steps of the episode's model as a JAX function of (fields, data): one host
    callback for the whole batch under vmap, then the new state's poses in JAX."""
    names = [f.name for f in dataclasses.fields(ModelFields)]

    def host(fields, time, qpos, qvel, act, ctrl, warmstart):
        batch = len(qpos.shape) - 1  # vmapped axes, flattened into one
        n = int(np.prod(qpos.shape[:batch]))

        def flat(a):
            return np.asarray(a, np.float64).reshape((n,) + a.shape[batch:])

        per_env = {name: flat(v) for name, v in zip(names, fields, strict=True)}
        out = engine.step(per_env, flat(time), flat(qpos), flat(qvel), flat(act), flat(ctrl),
                          flat(warmstart))
        shapes = (time.shape, qpos.shape, qvel.shape, act.shape, warmstart.shape)
        return tuple(np.asarray(o, np.float32).reshape(s) for o, s in zip(out, shapes, strict=True))

    def run(fields: ModelFields, data: mjx.Data) -> mjx.Data:
        like = (data.time, data.qpos, data.qvel, data.act, data.qacc_warmstart)
        shapes = tuple(jax.ShapeDtypeStruct(x.shape, jnp.float32) for x in like)
        time, qpos, qvel, act, warmstart = jax.pure_callback(
            host, shapes, [getattr(fields, n) for n in names], data.time, data.qpos,
            data.qvel, data.act, data.ctrl, data.qacc_warmstart, vmap_method="broadcast_all")
        data = data.replace(time=time, qpos=qpos, qvel=qvel, act=act, qacc_warmstart=warmstart)
        # The new state's poses, as mjx.step leaves them. The cameras' and lights' frames are
        # not recomputed: the env's cameras pose themselves from their bodies (camera.Camera).
        return mjx.kinematics(fields.apply(model), data)

    return run


def make(impl: str, mj: mujoco.MjModel, model: mjx.Model, substeps: int) -> PhysicsFn:
    """The physics of one control step for engine `impl` (IMPLS) on scene `mj` / `model`."""
    if resolve(impl) == "jax":
        return mjx_substeps(model, substeps)
    return c_substeps(CEngine(mj, substeps), model)
