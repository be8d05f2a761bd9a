"""Rollout logs as MCAP files that open in Foxglove, and a reader that loads them back.

Per env e and control step, the log holds:
- `/env{e}/step` (JSON): every number of the step (TCP pose, action, every reward term, P_k^t,
  v*_t, the grasp set, success), so Foxglove's Plot panel draws any of them;
- `/env{e}/scene` (foxglove.SceneUpdate): the object's and the gripper's geoms as primitives
  (boxes, spheres, capsules as a cylinder with two spheres, convex meshes as triangle lists) in
  the frame `env{e}`;
- `/tf` (foxglove.FrameTransforms): world -> env{e} (the envs side by side, 1 m apart along y)
  and env{e} -> env{e}/tcp;
and once, at the first step, `/env{e}/concept` (JSON): P_s and the target part.

`foxglove-sdk` (writing) and `mcap` (reading) are imported where they are used, so that
training without rollout logs needs neither.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import numpy as np

ENV_SPACING = 1.0  # m between the envs' frames in the log's world
BOX, SPHERE, CAPSULE, MESH = "box", "sphere", "capsule", "mesh"


class McapLogError(ValueError):
    """An MCAP log that is missing, truncated, corrupt or not one of ours."""


@dataclasses.dataclass(frozen=True)
class Scene:
    """What to draw: per geom G its name, type (box, sphere, capsule, mesh), colour [G, 4] and,
    per env E, its MuJoCo size [E, G, 3]; a mesh geom's triangles [F, 3, 3] in its frame."""

    names: tuple[str, ...]
    types: tuple[str, ...]
    rgba: np.ndarray
    sizes: np.ndarray
    meshes: dict[int, np.ndarray] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Recording:
    """Recorded rollouts of E envs over T control steps.

    `steps`: name -> [T, E, ...], among them `tcp_pos` [.., 3], `tcp_quat` [.., 4] (w, x, y, z),
    `geom_pos` [.., G, 3] and `geom_quat` [.., G, 4] (world); `concept`: name -> [E, ...]."""

    control_dt: float
    steps: dict[str, np.ndarray]
    concept: dict[str, np.ndarray]
    scene: Scene

    @property
    def num_envs(self) -> int:
        return int(self.steps["tcp_pos"].shape[1])


def _vector(v):
    from foxglove import messages as fm

    return fm.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quaternion(quat_wxyz):
    from foxglove import messages as fm

    w, x, y, z = (float(v) for v in quat_wxyz)
    return fm.Quaternion(x=x, y=y, z=z, w=w)


def _pose(pos, quat_wxyz):
    from foxglove import messages as fm

    return fm.Pose(position=_vector(pos), orientation=_quaternion(quat_wxyz))


def _rotate(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, u = quat_wxyz[0], quat_wxyz[1:]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _primitives(scene: Scene, env: int, pos: np.ndarray, quat: np.ndarray) -> dict[str, list]:
    """Foxglove primitives of every geom at poses pos [G, 3], quat [G, 4]."""
    from foxglove import messages as fm

    out = {"cubes": [], "spheres": [], "cylinders": [], "triangles": []}
    for g, kind in enumerate(scene.types):
        size = scene.sizes[env, g]
        r, gb, b, a = (float(v) for v in scene.rgba[g])
        color = fm.Color(r=r, g=gb, b=b, a=a)
        pose = _pose(pos[g], quat[g])
        if kind == BOX:
            out["cubes"].append(fm.CubePrimitive(pose=pose, color=color, size=fm.Vector3(
                x=2 * float(size[0]), y=2 * float(size[1]), z=2 * float(size[2]))))
        elif kind == SPHERE:
            d = 2 * float(size[0])
            out["spheres"].append(fm.SpherePrimitive(pose=pose, color=color,
                                                     size=fm.Vector3(x=d, y=d, z=d)))
        elif kind == CAPSULE:
            d, length = 2 * float(size[0]), 2 * float(size[1])
            out["cylinders"].append(fm.CylinderPrimitive(
                pose=pose, color=color, size=fm.Vector3(x=d, y=d, z=length), bottom_scale=1.0,
                top_scale=1.0))
            for end in (-1.0, 1.0):
                centre = pos[g] + _rotate(quat[g], np.array([0.0, 0.0, end * size[1]]))
                out["spheres"].append(fm.SpherePrimitive(pose=_pose(centre, quat[g]),
                                                         color=color,
                                                         size=fm.Vector3(x=d, y=d, z=d)))
        elif kind == MESH:
            points = [fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                      for p in scene.meshes[g].reshape(-1, 3)]
            out["triangles"].append(fm.TriangleListPrimitive(pose=pose, color=color,
                                                             points=points))
    return out


def _jsonable(value) -> object:
    value = np.asarray(value)
    return value.item() if value.ndim == 0 else value.tolist()


def write(path: str | pathlib.Path, recording: Recording) -> pathlib.Path:
    """Write `recording` to `path` (overwritten); returns the path."""
    import foxglove
    from foxglove import messages as fm
    from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    context = foxglove.Context()
    num_steps = recording.steps["tcp_pos"].shape[0]
    with foxglove.open_mcap(str(path), allow_overwrite=True, context=context):
        tf = FrameTransformsChannel("/tf", context=context)
        json_channel = lambda topic: foxglove.Channel(topic, message_encoding="json",
                                                      context=context)
        for e in range(recording.num_envs):
            step_ch, concept_ch = json_channel(f"/env{e}/step"), json_channel(f"/env{e}/concept")
            scene_ch = SceneUpdateChannel(f"/env{e}/scene", context=context)
            concept_ch.log(json.dumps({k: _jsonable(v[e]) for k, v in recording.concept.items()}
                                      ).encode(), log_time=0)
            for t in range(num_steps):
                ns = int(round(t * recording.control_dt * 1e9))
                stamp = fm.Timestamp(sec=ns // 10**9, nsec=ns % 10**9)
                row = {"time": t * recording.control_dt}
                row.update({k: _jsonable(v[t, e]) for k, v in recording.steps.items()
                            if not k.startswith("geom_")})
                step_ch.log(json.dumps(row).encode(), log_time=ns)
                steps = recording.steps
                entity = fm.SceneEntity(
                    timestamp=stamp, frame_id=f"env{e}", id="scene",
                    **_primitives(recording.scene, e, steps["geom_pos"][t, e],
                                  steps["geom_quat"][t, e]))
                scene_ch.log(fm.SceneUpdate(entities=[entity]), log_time=ns)
                tf.log(fm.FrameTransforms(transforms=[
                    fm.FrameTransform(timestamp=stamp, parent_frame_id="world",
                                      child_frame_id=f"env{e}",
                                      **_transform((0.0, e * ENV_SPACING, 0.0),
                                                   (1.0, 0.0, 0.0, 0.0))),
                    fm.FrameTransform(timestamp=stamp, parent_frame_id=f"env{e}",
                                      child_frame_id=f"env{e}/tcp",
                                      **_transform(steps["tcp_pos"][t, e],
                                                   steps["tcp_quat"][t, e]))]),
                       log_time=ns)
    return path


def _transform(pos, quat_wxyz) -> dict:
    """translation/rotation keyword arguments of a FrameTransform."""
    return {"translation": _vector(pos), "rotation": _quaternion(quat_wxyz)}


def read(path: str | pathlib.Path) -> dict[str, np.ndarray]:
    """The numbers of a log: every step field [T, E, ...] and every concept field [E, ...]
    (geom poses and the scene are for viewing and are not read back)."""
    from mcap.reader import make_reader

    path = pathlib.Path(path)
    if not path.is_file():
        raise McapLogError(f"no MCAP log at {path}")
    steps: dict[int, list[dict]] = {}
    concept: dict[int, dict] = {}
    try:
        with path.open("rb") as f:
            for _, channel, message in make_reader(f).iter_messages():
                parts = channel.topic.strip("/").split("/")
                if len(parts) != 2 or not parts[0].startswith("env"):
                    continue
                env = int(parts[0][3:])
                if parts[1] == "step":
                    steps.setdefault(env, []).append(json.loads(message.data))
                elif parts[1] == "concept":
                    concept[env] = json.loads(message.data)
    except Exception as e:  # the reader and its decompressors raise many kinds on bad bytes
        raise McapLogError(f"{path}: truncated or corrupt MCAP log ({type(e).__name__}: {e})"
                           ) from e
    if not steps:
        raise McapLogError(f"{path}: no /env<i>/step messages; not a sage-jax rollout log")
    envs = sorted(steps)
    if envs != list(range(len(envs))) or len({len(steps[e]) for e in envs}) != 1:
        raise McapLogError(f"{path}: envs {envs} do not all have the same number of steps")
    out = {k: np.stack([np.asarray([row[k] for row in steps[e]]) for e in envs], axis=1)
           for k in steps[envs[0]][0]}
    for k in concept.get(envs[0], {}):
        out[f"concept/{k}"] = np.stack([np.asarray(concept[e][k]) for e in envs])
    return out
