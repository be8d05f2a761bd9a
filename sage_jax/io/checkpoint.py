"""Atomic, checksummed checkpoints of a pytree (leaves as .npz, structure from a template),
the newest K kept. A write goes to a temporary file, is synced and renamed into place, then read
back and verified before any older checkpoint is deleted; a failed write (a full disk) removes
its temporary file and leaves every earlier checkpoint as it was. `newest_good` skips a newest
checkpoint that is truncated or corrupt and says why."""

from __future__ import annotations

import hashlib
import os
import pathlib
import re
import tempfile
import zipfile

import jax
import numpy as np

_NAME = re.compile(r"^ckpt_(\d{8})\.npz$")


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable or does not fit the run."""


def digest(step: int, leaves: list[np.ndarray]) -> str:
    """SHA-256 over the step and every leaf's dtype, shape and bytes, in order."""
    h = hashlib.sha256(np.int64(step).tobytes())
    for x in leaves:
        h.update(f"{x.dtype.str}{x.shape}".encode())
        h.update(np.ascontiguousarray(x).tobytes())
    return h.hexdigest()


def save(directory: str | os.PathLike, step: int, tree, keep: int = 3) -> pathlib.Path:
    """Write `tree` as ckpt_<step>.npz with its checksum, atomically; once it reads back
    whole, keep the newest `keep`. An OSError (ENOSPC, EIO) leaves the directory as it was."""
    directory = pathlib.Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    leaves = [np.asarray(x) for x in jax.tree.leaves(jax.device_get(tree))]
    path = path_of(directory, step)
    for stale in directory.glob("*.tmp"):  # a write cut by a kill (one writer: the run's lock)
        stale.unlink(missing_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, step=np.int64(step), sha256=np.array(digest(step, leaves)),
                     **{f"leaf_{i}": x for i, x in enumerate(leaves)})
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    verify(path)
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


def read(path: str | os.PathLike) -> tuple[int, list[np.ndarray]]:
    """(step, leaves) of a checkpoint whose checksum matches (one written before checksums is
    read as it is); CheckpointError naming the file and what is wrong otherwise (unreadable,
    truncated, a leaf missing, bytes changed)."""
    path = pathlib.Path(path)
    try:
        with np.load(path) as f:
            names = set(f.files)
            step = int(f["step"])
            count = sum(name.startswith("leaf_") for name in names)
            leaves = [f[f"leaf_{i}"] for i in range(count)]
            stored = str(f["sha256"]) if "sha256" in names else None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise CheckpointError(f"cannot read checkpoint {path}: {e}") from e
    if stored is not None and stored != digest(step, leaves):
        raise CheckpointError(f"checkpoint {path}: checksum mismatch (changed or incomplete)")
    return step, leaves


def verify(path: str | os.PathLike) -> None:
    """CheckpointError unless the checkpoint at `path` reads back whole (`read`)."""
    read(path)


def newest_good(directory: str | os.PathLike) -> tuple[pathlib.Path, list[str]]:
    """The newest checkpoint in `directory` that reads back whole, and why each newer one was
    skipped; CheckpointError when none does."""
    skipped = []
    for path in reversed(list_checkpoints(directory)):
        try:
            verify(path)
            return path, skipped
        except CheckpointError as e:
            skipped.append(str(e))
    raise CheckpointError(f"no readable checkpoint in {directory}"
                          + (f" ({'; '.join(skipped)})" if skipped else ""))


def load(path: str | os.PathLike, template) -> tuple[int, object]:
    """(step, tree) from a checkpoint, shaped like `template` (a tree of the same structure)."""
    path = pathlib.Path(path)
    step, leaves = read(path)
    ref, treedef = jax.tree_util.tree_flatten_with_path(template)
    mismatch = f"checkpoint {path} does not match this run's configuration"
    if len(leaves) != len(ref):
        raise CheckpointError(f"{mismatch} ({len(leaves)} arrays, expected {len(ref)})")
    for a, (key, b) in zip(leaves, ref, strict=True):
        if a.shape != np.shape(b):
            raise CheckpointError(f"{mismatch}: {jax.tree_util.keystr(key)} is "
                                  f"{list(a.shape)} there, {list(np.shape(b))} here")
    return step, jax.tree.unflatten(treedef, [jax.numpy.asarray(x) for x in leaves])
