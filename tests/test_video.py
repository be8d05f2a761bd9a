"""Offscreen video of recorded rollouts (MuJoCo's renderer with EGL, in a subprocess so that
MUJOCO_GL is set before MuJoCo is imported)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from sage_jax.io import video

RENDER = """
import jax, sys
from sage_jax.algos import demos, record
from sage_jax import tasks
env = tasks.make("drawer", episode_steps=4)
keys = jax.random.split(jax.random.PRNGKey(0), 2)
policy = demos.expert_policy(demos.ScriptedExpert(env))
recording = record.recorder(env, policy)(keys)
record.write_video(env, keys, recording, sys.argv[1], width=32, height=24)
"""


@pytest.mark.heavy
def test_a_rollout_renders_to_a_gif_of_tiny_frames(tmp_path):
    path = tmp_path / "rollout.gif"
    env = dict(os.environ, MUJOCO_GL="egl", PYOPENGL_PLATFORM="egl")
    subprocess.run([sys.executable, "-c", RENDER, str(path)], check=True, env=env,
                   cwd=os.path.dirname(os.path.dirname(__file__)), timeout=600)
    from PIL import Image

    gif = Image.open(path)
    assert gif.n_frames == 3 and gif.size == (64, 24)  # 4-step episode less one; 2 envs wide
    frames = []
    for i in range(gif.n_frames):
        gif.seek(i)
        frames.append(np.asarray(gif.convert("RGB"), np.float32))
    assert all(f.std() > 1.0 for f in frames)  # a scene, not a blank image


def test_without_a_backend_the_error_says_what_to_set(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    with pytest.raises(video.VideoError, match="MUJOCO_GL set to one of"):
        video.render([], np.zeros((1, 0, 1)))
