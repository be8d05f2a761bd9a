"""Episode datasets on disk (docs/datasets.md): a folder holding `meta.json` and npz shards,
each shard B rollouts × T control steps of every recorded array ([B, T, ...]); read back
whole, by shard, or as shuffled flat transition batches. `meta.json` is written last and lists
each shard's SHA-256, so a folder whose recording was cut off, or a shard truncated or changed
since, is refused with the file named."""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import zipfile
from collections.abc import Iterable, Iterator

import numpy as np

FORMAT = "sage-jax-dataset/1"
META = "meta.json"


class DatasetError(ValueError):
    """A dataset folder that cannot be read as written: the message names the file."""


def sha256(path: pathlib.Path) -> str:
    """The SHA-256 of a file's bytes, hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def shard_name(index: int) -> str:
    """The file name of shard `index`."""
    return f"shard_{index:05d}.npz"


def write(out_dir: str | os.PathLike, shards: Iterable[dict[str, np.ndarray]],
          meta: dict) -> pathlib.Path:
    """Write `shards` ({name: [B, T, ...]}, the same names, dtypes and per-step shapes in each)
    into `out_dir`, then `meta.json` (`meta` plus the format, every array's per-step shape and
    dtype, and each shard's file, rollouts and SHA-256); returns the folder."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if (out / META).exists():
        raise DatasetError(f"{out / META} exists: record into a new folder")
    listed, spec = [], None
    for i, arrays in enumerate(shards):
        arrays = {k: np.asarray(v) for k, v in arrays.items()}
        shape = {k: [list(v.shape[2:]), v.dtype.str] for k, v in arrays.items()}
        if spec is not None and shape != spec:
            raise DatasetError(f"shard {i}'s arrays differ from shard 0's")
        spec = shape
        path = out / shard_name(i)
        np.savez(path, **arrays)
        rollouts, steps = next(iter(arrays.values())).shape[:2]
        listed.append({"file": path.name, "rollouts": int(rollouts), "sha256": sha256(path)})
    if spec is None:
        raise DatasetError(f"{out}: no shard to write")
    meta = {**meta, "format": FORMAT, "steps_per_rollout": int(steps), "arrays": spec,
            "shards": listed, "rollouts": sum(s["rollouts"] for s in listed)}
    tmp = out / (META + ".tmp")
    tmp.write_text(json.dumps(meta, indent=1))
    os.replace(tmp, out / META)
    return out


class Dataset:
    """A dataset folder, checked when opened: its `meta.json`, every shard's presence and
    SHA-256. `meta` is the recording's metadata (task, env config, policy, seed, counts)."""

    def __init__(self, path: str | os.PathLike):
        self.path = pathlib.Path(path)
        meta_file = self.path / META
        if not meta_file.is_file():
            raise DatasetError(f"{meta_file} is missing: not a dataset folder, or its "
                               f"recording did not finish")
        try:
            self.meta = json.loads(meta_file.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise DatasetError(f"{meta_file} is not valid JSON: {e}") from None
        if self.meta.get("format") != FORMAT:
            raise DatasetError(f"{meta_file}: format {self.meta.get('format')!r}, this "
                               f"reader reads {FORMAT!r}")
        for shard in self.meta["shards"]:
            file = self.path / shard["file"]
            if not file.is_file():
                raise DatasetError(f"{file} is missing (listed in {META})")
            if sha256(file) != shard["sha256"]:
                raise DatasetError(f"{file} is truncated or changed since it was recorded "
                                   f"(its SHA-256 differs from {META}'s)")

    def __len__(self) -> int:
        """The number of transitions (rollouts × steps)."""
        return self.meta["rollouts"] * self.meta["steps_per_rollout"]

    def shard(self, index: int) -> dict[str, np.ndarray]:
        """Shard `index`'s arrays, {name: [B, T, ...]}, checked against `meta.json`."""
        entry = self.meta["shards"][index]
        file = self.path / entry["file"]
        try:
            with np.load(file) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
            raise DatasetError(f"{file} cannot be read: {e}") from None
        expected = (entry["rollouts"], self.meta["steps_per_rollout"])
        for name, (shape, dtype) in self.meta["arrays"].items():
            if name not in arrays:
                raise DatasetError(f"{file} lacks the array '{name}'")
            if arrays[name].shape != (*expected, *shape) or arrays[name].dtype.str != dtype:
                raise DatasetError(f"{file}: '{name}' is {arrays[name].dtype.str}"
                                   f"{list(arrays[name].shape)}, {META} says {dtype}"
                                   f"{[*expected, *shape]}")
        return arrays

    def rollouts(self) -> dict[str, np.ndarray]:
        """Every shard's arrays joined along the rollout axis, {name: [R, T, ...]}."""
        shards = [self.shard(i) for i in range(len(self.meta["shards"]))]
        return {k: np.concatenate([s[k] for s in shards]) for k in shards[0]}

    def transitions(self) -> dict[str, np.ndarray]:
        """Every recorded step as one flat batch, {name: [R·T, ...]}, rollout-major."""
        return {k: v.reshape(-1, *v.shape[2:]) for k, v in self.rollouts().items()}

    def batches(self, batch_size: int, seed: int = 0) -> Iterator[dict[str, np.ndarray]]:
        """Endless shuffled batches of `batch_size` transitions, {name: [batch_size, ...]}:
        each pass visits the shards in a new order and every transition once (a shard at a
        time in memory, the remainder carried into the next shard's batches)."""
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        rng = np.random.default_rng(seed)
        carry: dict[str, np.ndarray] | None = None
        while True:
            for index in rng.permutation(len(self.meta["shards"])):
                flat = {k: v.reshape(-1, *v.shape[2:]) for k, v in self.shard(index).items()}
                order = rng.permutation(len(next(iter(flat.values()))))
                flat = {k: v[order] for k, v in flat.items()}
                if carry is not None:
                    flat = {k: np.concatenate([carry[k], v]) for k, v in flat.items()}
                n = len(next(iter(flat.values())))
                for start in range(0, n - batch_size + 1, batch_size):
                    yield {k: v[start:start + batch_size] for k, v in flat.items()}
                rest = n - n % batch_size
                carry = {k: v[rest:] for k, v in flat.items()}
