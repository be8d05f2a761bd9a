"""Ray-cast camera: depth, per-pixel part segmentation and point map (mjx.ray), and the target
part's point cloud. Pixel (0, 0) is the top-left; rays go through pixel centres."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from sage_jax.observation import BACKGROUND, CARCASS, FLOOR, GRIPPER, HANDLE, PART, TARGET_LABELS

NO_HIT_DEPTH = 0.0  # depth written where a ray hits nothing


def geom_labels(mj: mujoco.MjModel, parts: tuple[str, ...] = ("part",)
                ) -> tuple[np.ndarray, np.ndarray]:
    """Label of every geom, and the index in `parts` (movable part body names) of the part it
    belongs to (-1: none); [ngeom] each. A part's geoms are labelled handle when their name
    has 'handle' in it, part otherwise; the rest by name (floor and the free objects' table as
    floor, carcass_*) or body (gripper)."""
    hand = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "hand")
    body_ids = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, n) for n in parts]
    labels = np.full(mj.ngeom, BACKGROUND, np.int32)
    part_of = np.full(mj.ngeom, -1, np.int32)
    for g in range(mj.ngeom):
        name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        body = mj.geom_bodyid[g]
        if body in body_ids:
            part_of[g] = body_ids.index(body)
            labels[g] = HANDLE if "handle" in name else PART
        elif name in ("floor", "table"):
            labels[g] = FLOOR
        elif name.startswith("carcass"):
            labels[g] = CARCASS
        elif body == hand or mj.body_rootid[body] == mj.body_rootid[hand]:
            labels[g] = GRIPPER
    return labels, part_of


@dataclasses.dataclass(frozen=True)
class Camera:
    """A camera of the model, cast at width × height rays: fixed in the world, or riding on a
    body (a wrist camera), whose own geoms its rays pass through."""

    origin: np.ndarray  # [3]
    forward: np.ndarray  # [3], the optical axis
    dirs: np.ndarray  # [H*W, 3] unit ray directions
    labels: np.ndarray  # [ngeom + 1] geom id + 1 -> label (index 0: no hit)
    part_of: np.ndarray  # [ngeom + 1] geom id + 1 -> movable part index (-1: none)
    width: int
    height: int
    body: int = -1  # the body it rides on (origin, forward, dirs in its frame); -1: the world

    @staticmethod
    def from_model(mj: mujoco.MjModel, name: str, width: int, height: int,
                   parts: tuple[str, ...] = ("part",)) -> Camera:
        """Rays of camera `name` (pinhole with the model's fovy) at the given resolution;
        `parts` names the movable parts' bodies."""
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
        labels, part_of = geom_labels(mj, parts)
        origin, forward = data.cam_xpos[cam], -rot[:, 2]
        body = int(mj.cam_bodyid[cam]) or -1
        if body >= 0:  # into the body's frame
            body_rot = data.xmat[body].reshape(3, 3)
            origin = body_rot.T @ (origin - data.xpos[body])
            forward, dirs = body_rot.T @ forward, dirs @ body_rot
        return Camera(origin=origin.astype(np.float32), forward=forward.astype(np.float32),
                      dirs=dirs.astype(np.float32),
                      labels=np.concatenate([[BACKGROUND], labels]).astype(np.int32),
                      part_of=np.concatenate([[-1], part_of]).astype(np.int32),
                      width=width, height=height, body=body)

    def pose(self, d: mjx.Data) -> tuple[jax.Array, jax.Array, jax.Array]:
        """World origin [3], optical axis [3] and ray directions [H*W, 3] in this state."""
        origin, forward, dirs = (jnp.asarray(x, jnp.float32)
                                 for x in (self.origin, self.forward, self.dirs))
        if self.body < 0:
            return origin, forward, dirs
        rot = d.xmat[self.body]
        return d.xpos[self.body] + rot @ origin, rot @ forward, dirs @ rot.T

    def cast(self, m: mjx.Model, d: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """Ray distance [H*W] (-1 where nothing is hit) and geom id [H*W] (-1: none)."""
        origin, _, dirs = self.pose(d)
        return self._cast(m, d, origin, dirs)

    def _cast(self, m: mjx.Model, d: mjx.Data, origin: jax.Array, dirs: jax.Array
              ) -> tuple[jax.Array, jax.Array]:
        """`cast` from a pose already computed: origin [3], directions [H*W, 3]."""
        return jax.vmap(lambda v: mjx.ray(m, d, origin, v, bodyexclude=self.body))(dirs)

    def render(self, m: mjx.Model, d: mjx.Data, target: jax.Array | int = 0
               ) -> dict[str, jax.Array]:
        """depth [H, W] (along the optical axis, 0 where no hit), seg [H, W] int32 labels (the
        movable part `target` as part/handle, the other movable parts as carcass), points
        [H, W, 3] world point map (the camera origin where no hit)."""
        with jax.named_scope("camera"):
            origin, forward, dirs = self.pose(d)
            dist, geom = self._cast(m, d, origin, dirs)
            hit = geom >= 0
            dist = jnp.where(hit, dist, 0.0)
            depth = dist * (dirs @ forward)
            points = origin + dist[:, None] * dirs
            part = jnp.asarray(self.part_of)[geom + 1]
            seg = jnp.where((part >= 0) & (part != target), CARCASS,
                            jnp.asarray(self.labels)[geom + 1])
            shape = (self.height, self.width)
            return {"depth": jnp.where(hit, depth, NO_HIT_DEPTH).reshape(shape),
                    "seg": seg.reshape(shape), "points": points.reshape(*shape, 3)}


def part_point_cloud(key: jax.Array, points: jax.Array, seg: jax.Array,
                     num_points: int = 2048, noise_std: float = 0.0) -> tuple[jax.Array, jax.Array]:
    """N points of the target part (labels part + handle) drawn from a point map, with Gaussian
    sensor noise; [H, W, 3], [H, W] -> points [N, 3], count of visible part pixels [].

    Systematic sampling over the visible part pixels (in image order, one random offset): each
    pixel is drawn N / count times, rounded either way, so the cloud covers the part evenly; it
    costs O(H·W + N log H·W), not a draw per (point, pixel) pair. With no part pixel visible
    every point is the map's first point and the count is 0 (the caller decides what that means).
    """
    flat = points.reshape(-1, 3)
    mask = jnp.isin(seg.reshape(-1), jnp.asarray(TARGET_LABELS))
    visible = jnp.cumsum(mask)  # part pixels up to and including each pixel
    count = visible[-1]
    k_idx, k_noise = jax.random.split(key)
    u = (jnp.arange(num_points) + jax.random.uniform(k_idx)) * (count / num_points)
    idx = jnp.searchsorted(visible, u, side="right")  # the pixel holding the u-th part pixel
    idx = jnp.where(count > 0, jnp.minimum(idx, flat.shape[0] - 1), 0)
    cloud = flat[idx] + noise_std * jax.random.normal(k_noise, (num_points, 3))
    return cloud, count
