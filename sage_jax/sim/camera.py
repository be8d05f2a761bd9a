"""Ray-cast camera: depth, per-pixel part segmentation and point map (mjx.ray), and the target
part's point cloud. Pixel (0, 0) is the top-left; rays go through pixel centres."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

# Segmentation labels.
BACKGROUND, FLOOR, CARCASS, PART, HANDLE, GRIPPER = range(6)
LABEL_NAMES = ("background", "floor", "carcass", "part", "handle", "gripper")
TARGET_LABELS = (PART, HANDLE)
NO_HIT_DEPTH = 0.0  # depth written where a ray hits nothing


def geom_labels(mj: mujoco.MjModel) -> np.ndarray:
    """Part label of every geom, from its name (carcass_*, part_*, handle_*) or body; [ngeom]."""
    hand = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "hand")
    labels = np.full(mj.ngeom, BACKGROUND, np.int32)
    for g in range(mj.ngeom):
        name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        body = mj.geom_bodyid[g]
        if name == "floor":
            labels[g] = FLOOR
        elif name.startswith("carcass"):
            labels[g] = CARCASS
        elif name.startswith("part"):
            labels[g] = PART
        elif name.startswith("handle"):
            labels[g] = HANDLE
        elif body == hand or mj.body_rootid[body] == mj.body_rootid[hand]:
            labels[g] = GRIPPER
    return labels


@dataclasses.dataclass(frozen=True)
class Camera:
    """A fixed world camera of the model, cast at width × height rays."""

    origin: np.ndarray  # [3]
    forward: np.ndarray  # [3], the optical axis
    dirs: np.ndarray  # [H*W, 3] unit ray directions (world)
    labels: np.ndarray  # [ngeom + 1] geom id + 1 -> label (index 0: no hit)
    width: int
    height: int

    @staticmethod
    def from_model(mj: mujoco.MjModel, name: str, width: int, height: int) -> Camera:
        """Rays of camera `name` (pinhole with the model's fovy) at the given resolution."""
        cam = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if cam < 0:
            raise ValueError(f"model has no camera '{name}'")
        if width < 1 or height < 1:
            raise ValueError(f"camera resolution must be >= 1, got {width}x{height}")
        data = mujoco.MjData(mj)
        mujoco.mj_kinematics(mj, data)
        mujoco.mj_camlight(mj, data)
        rot = data.cam_xmat[cam].reshape(3, 3)
        half_h = np.tan(0.5 * np.deg2rad(mj.cam_fovy[cam]))
        half_w = half_h * width / height
        u = ((np.arange(width) + 0.5) / width * 2 - 1) * half_w
        v = (1 - (np.arange(height) + 0.5) / height * 2) * half_h
        uu, vv = np.meshgrid(u, v)
        local = np.stack([uu, vv, -np.ones_like(uu)], -1).reshape(-1, 3)
        dirs = local @ rot.T
        dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
        labels = np.concatenate([[BACKGROUND], geom_labels(mj)]).astype(np.int32)
        return Camera(origin=data.cam_xpos[cam].copy(), forward=-rot[:, 2].copy(),
                      dirs=dirs.astype(np.float32), labels=labels, width=width, height=height)

    def cast(self, m: mjx.Model, d: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """Ray distance [H*W] (-1 where nothing is hit) and geom id [H*W] (-1: none)."""
        origin = jnp.asarray(self.origin, jnp.float32)
        return jax.vmap(lambda v: mjx.ray(m, d, origin, v))(jnp.asarray(self.dirs))

    def render(self, m: mjx.Model, d: mjx.Data) -> dict[str, jax.Array]:
        """depth [H, W] (along the optical axis, 0 where no hit), seg [H, W] int32 labels,
        points [H, W, 3] world point map (the camera origin where no hit)."""
        with jax.named_scope("camera"):
            dist, geom = self.cast(m, d)
            hit = geom >= 0
            dist = jnp.where(hit, dist, 0.0)
            dirs = jnp.asarray(self.dirs)
            depth = dist * (dirs @ jnp.asarray(self.forward, jnp.float32))
            points = jnp.asarray(self.origin, jnp.float32) + dist[:, None] * dirs
            seg = jnp.asarray(self.labels)[geom + 1]
            shape = (self.height, self.width)
            return {"depth": jnp.where(hit, depth, NO_HIT_DEPTH).reshape(shape),
                    "seg": seg.reshape(shape), "points": points.reshape(*shape, 3)}


def part_point_cloud(key: jax.Array, points: jax.Array, seg: jax.Array,
                     num_points: int = 2048, noise_std: float = 0.0) -> tuple[jax.Array, jax.Array]:
    """N points of the target part (labels part + handle) drawn from a point map, with Gaussian
    sensor noise; [H, W, 3], [H, W] -> points [N, 3], count of visible part pixels [].

    Points are drawn with replacement when fewer pixels are visible than N; with none visible
    every point is the map's first point and the count is 0 (the caller decides what that means).
    """
    flat = points.reshape(-1, 3)
    mask = jnp.isin(seg.reshape(-1), jnp.asarray(TARGET_LABELS))
    count = jnp.sum(mask)
    k_idx, k_noise = jax.random.split(key)
    logits = jnp.where(mask, 0.0, -jnp.inf)
    logits = jnp.where(count > 0, logits, 0.0)
    idx = jax.random.categorical(k_idx, logits, shape=(num_points,))
    idx = jnp.where(count > 0, idx, 0)
    cloud = flat[idx] + noise_std * jax.random.normal(k_noise, (num_points, 3))
    return cloud, count
