"""Atomic checkpoints of a pytree (leaves as .npz, structure from a template), last K kept."""

from __future__ import annotations

import os
import pathlib
import re
import tempfile

import jax
import numpy as np

_NAME = re.compile(r"^ckpt_(\d{8})\.npz$")


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable or does not fit the run."""


def save(directory: str | os.PathLike, step: int, tree, keep: int = 3) -> pathlib.Path:
    """Write `tree` as ckpt_<step>.npz atomically (temp file + rename); keep the newest `keep`."""
    directory = pathlib.Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    leaves = [np.asarray(x) for x in jax.tree.leaves(jax.device_get(tree))]
    path = path_of(directory, step)
    fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
    with os.fdopen(fd, "wb") as f:
        np.savez(f, step=np.int64(step), **{f"leaf_{i}": x for i, x in enumerate(leaves)})
    os.replace(tmp, path)
    for old in list_checkpoints(directory)[:-keep]:
        old.unlink()
    return path


def path_of(directory: str | os.PathLike, step: int) -> pathlib.Path:
    """Where the checkpoint of iteration `step` lives in `directory`."""
    return pathlib.Path(directory) / f"ckpt_{step:08d}.npz"


def step_of(path: str | os.PathLike) -> int:
    """The iteration of a checkpoint file, from its name."""
    found = _NAME.match(pathlib.Path(path).name)
    if found is None:
        raise CheckpointError(f"{path}: not a checkpoint file (ckpt_<8 digits>.npz)")
    return int(found.group(1))


def list_checkpoints(directory: str | os.PathLike) -> list[pathlib.Path]:
    """Checkpoint files in `directory`, oldest first."""
    directory = pathlib.Path(directory)
    if not directory.is_dir():
        return []
    return sorted(p for p in directory.iterdir() if _NAME.match(p.name))


def latest(directory: str | os.PathLike) -> pathlib.Path:
    """The newest checkpoint in `directory`; CheckpointError when there is none."""
    found = list_checkpoints(directory)
    if not found:
        raise CheckpointError(f"no checkpoint in {directory}")
    return found[-1]


def at(directory: str | os.PathLike, step: int) -> pathlib.Path:
    """The checkpoint of iteration `step` in `directory`; CheckpointError when it is not kept."""
    path = path_of(directory, step)
    if not path.is_file():
        kept = [step_of(p) for p in list_checkpoints(directory)]
        raise CheckpointError(f"no checkpoint of iteration {step} in {directory} "
                              f"(kept: {kept or 'none'})")
    return path


def load(path: str | os.PathLike, template) -> tuple[int, object]:
    """(step, tree) from a checkpoint, shaped like `template` (a tree of the same structure)."""
    path = pathlib.Path(path)
    try:
        with np.load(path) as f:
            step = int(f["step"])
            leaves = [f[f"leaf_{i}"] for i in range(len(f.files) - 1)]
    except (OSError, ValueError, KeyError) as e:
        raise CheckpointError(f"cannot read checkpoint {path}: {e}") from e
    ref, treedef = jax.tree_util.tree_flatten_with_path(template)
    mismatch = f"checkpoint {path} does not match this run's configuration"
    if len(leaves) != len(ref):
        raise CheckpointError(f"{mismatch} ({len(leaves)} arrays, expected {len(ref)})")
    for a, (key, b) in zip(leaves, ref, strict=True):
        if a.shape != np.shape(b):
            raise CheckpointError(f"{mismatch}: {jax.tree_util.keystr(key)} is "
                                  f"{list(a.shape)} there, {list(np.shape(b))} here")
    return step, jax.tree.unflatten(treedef, [jax.numpy.asarray(x) for x in leaves])
