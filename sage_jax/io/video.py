"""Videos of rollouts with MuJoCo's offscreen renderer, written as animated GIFs (Pillow).

Offscreen rendering needs an OpenGL backend chosen before MuJoCo is imported: `MUJOCO_GL=egl`
(system package libegl1, with Mesa's libgl1-mesa-dri for a CPU-only machine) or
`MUJOCO_GL=osmesa` (libosmesa6). Without one, `render` raises VideoError saying so.
"""

from __future__ import annotations

import os
import pathlib

import mujoco
import numpy as np

BACKENDS = ("egl", "osmesa")


class VideoError(RuntimeError):
    """No offscreen OpenGL backend, or frames that cannot be written."""


def render(models: list[mujoco.MjModel], qpos: np.ndarray, width: int = 160,
           height: int = 120, camera: str = "front") -> np.ndarray:
    """Frames [T, H, E·W, 3] uint8 of E envs side by side: env e's model `models[e]` at the
    joint positions qpos [T, E, nq], seen by `camera`."""
    backend = os.environ.get("MUJOCO_GL", "")
    if backend not in BACKENDS:
        raise VideoError(f"offscreen rendering needs MUJOCO_GL set to one of {BACKENDS} before "
                         f"Python starts (got '{backend}'); see sage_jax/io/video.py")
    frames = np.zeros((qpos.shape[0], height, len(models) * width, 3), np.uint8)
    for e, model in enumerate(models):
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        data = mujoco.MjData(model)
        try:
            renderer = mujoco.Renderer(model, height, width)
        except Exception as e:  # the GL backend failed to start
            raise VideoError(f"MUJOCO_GL={backend}: cannot start the renderer ({e})") from e
        try:
            for t in range(qpos.shape[0]):
                data.qpos[:] = qpos[t, e]
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, camera=camera)
                frames[t, :, e * width:(e + 1) * width] = renderer.render()
        finally:
            renderer.close()
    return frames


def write_gif(path: str | pathlib.Path, frames: np.ndarray, fps: float) -> pathlib.Path:
    """An animated GIF of frames [T, H, W, 3] at `fps`; returns the path."""
    from PIL import Image

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=max(1, int(round(1000 / fps))))
    return path
