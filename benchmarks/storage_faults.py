"""Reliability of what a run writes: corrupt newest checkpoints and a full disk at every write
site, on a real trainer's checkpoints, in one process.

    python -m benchmarks.storage_faults --cases 50 --json faults_storage.json

Corruptions (each case on fresh copies of two checkpoints of the same run, the newer one
damaged at a random place): the file cut at a random length, one random byte of the file
flipped, one random byte of one leaf's array flipped (the archive still a valid zip), one
random leaf deleted. Per case: whether `checkpoint.newest_good` skipped the newer one naming
it, and whether what it then reads is bit-identical to what was saved. A flip that lands
outside the data (a zip header's timestamp, say) leaves the newer one whole: it is read, and
counted as harmless if bit-identical.

A full disk (ENOSPC) at each write site: the checkpoint's array write cut after a random number
of bytes, its fsync, its rename into place; a metrics row cut after a random number of bytes;
an MCAP rollout log. Per case: whether the error reached the caller (checkpoint, row: training
stops with a message; a rollout log never stops training) and whether every file already in
the run directory is byte-identical afterwards, with no temporary file left.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import pathlib
import random
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from unittest import mock

import jax
import numpy as np

from benchmarks import report
from sage_jax.algos import config, loop
from sage_jax.algos.trainer import Trainer
from sage_jax.io import checkpoint
from sage_jax.io.metrics import MetricsLog

RUN = ["task=drawer", "algo=ppo", "warmup=none", "num_envs=4", "algo.rollout_steps=8",
       "env.episode_steps=16", "policy.hidden=[16]", "rollout_log_envs=1"]


NPY_HEADER = 128  # bytes before an .npy member's data (numpy's format 1.0, padded)


def _full_disk(*_, **__):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _rewrite(path: pathlib.Path, edit: Callable[[dict[str, bytes]], None]) -> None:
    """The checkpoint archive at `path` with its members edited by `edit` (a valid zip)."""
    with zipfile.ZipFile(path) as z:
        members = {name: z.read(name) for name in z.namelist()}
    edit(members)
    with zipfile.ZipFile(path, "w") as z:
        for name, raw in members.items():
            z.writestr(name, raw)


def _leaves(members: dict[str, bytes]) -> list[str]:
    return sorted(n for n in members if n.startswith("leaf_"))


def truncate(path: pathlib.Path, rng: random.Random) -> None:
    raw = path.read_bytes()
    path.write_bytes(raw[: rng.randrange(len(raw))])


def flip_file_byte(path: pathlib.Path, rng: random.Random) -> None:
    raw = bytearray(path.read_bytes())
    raw[rng.randrange(len(raw))] ^= 1 << rng.randrange(8)
    path.write_bytes(bytes(raw))


def flip_leaf_byte(path: pathlib.Path, rng: random.Random) -> None:
    def edit(members):
        name = rng.choice([n for n in _leaves(members) if len(members[n]) > NPY_HEADER])
        data = bytearray(members[name])
        data[rng.randrange(NPY_HEADER, len(data))] ^= 1 << rng.randrange(8)
        members[name] = bytes(data)
    _rewrite(path, edit)


def drop_leaf(path: pathlib.Path, rng: random.Random) -> None:
    _rewrite(path, lambda members: members.pop(rng.choice(_leaves(members))))


CORRUPTIONS = {f.__name__: f for f in (truncate, flip_file_byte, flip_leaf_byte, drop_leaf)}


def corruption_case(kind: str, tree, scratch: pathlib.Path, rng: random.Random) -> dict:
    """Two checkpoints, the newer damaged by `kind`: what the run reads next, and whether it
    is whole. outcome: fell_back (the newer skipped, named), harmless (the newer still reads
    back bit-identical), or failed."""
    shutil.rmtree(scratch, ignore_errors=True)
    checkpoint.save(scratch, 1, tree)
    newest = checkpoint.save(scratch, 2, tree)
    _, saved = checkpoint.read(newest)
    CORRUPTIONS[kind](newest, rng)
    try:
        path, skipped = checkpoint.newest_good(scratch)
        _, leaves = checkpoint.read(path)
    except checkpoint.CheckpointError as e:
        return {"kind": kind, "outcome": "failed", "error": str(e)[:200]}
    identical = all(np.array_equal(a, b) for a, b in zip(leaves, saved, strict=True))
    fell_back = checkpoint.step_of(path) == 1 and len(skipped) == 1 and newest.name in skipped[0]
    outcome = ("fell_back" if fell_back and identical else
               "harmless" if checkpoint.step_of(path) == 2 and identical else "failed")
    return {"kind": kind, "outcome": outcome}


class _ShortWrite:
    """A file whose writes put down `budget` bytes in all, then fail with ENOSPC; everything
    else is the file's own."""

    def __init__(self, f, budget: int):
        self.f, self.budget = f, budget

    def write(self, data) -> int:
        data = bytes(data)
        if len(data) > self.budget:
            self.f.write(data[: self.budget])
            self.budget = 0
            _full_disk()
        self.budget -= len(data)
        return self.f.write(data)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.f.close()

    def __getattr__(self, name):
        return getattr(self.f, name)


def _snapshot(directory: pathlib.Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*"))
            if p.is_file()}


@contextlib.contextmanager
def _cut_after(target: str, opener: Callable, budget: int) -> Iterator[None]:
    """`target` (os.fdopen / builtins.open) returning files that fail after `budget` bytes."""
    with mock.patch(target, lambda *a, **k: _ShortWrite(opener(*a, **k), budget)):
        yield


def full_disk_case(site: str, tree, record: Callable, params, run_dir: pathlib.Path,
                   rng: random.Random) -> dict:
    """ENOSPC at `site` of a run directory holding a checkpoint, rows and a rollout log."""
    shutil.rmtree(run_dir, ignore_errors=True)
    checkpoints, log = run_dir / "checkpoints", MetricsLog(run_dir / "metrics.jsonl")
    checkpoint.save(checkpoints, 1, tree)
    for i in range(3):
        log.write({"iteration": i, "success": 0.25 * i})
    before = _snapshot(run_dir)
    size = checkpoint.path_of(checkpoints, 1).stat().st_size
    patches = {
        "checkpoint_write": lambda: _cut_after("os.fdopen", os.fdopen, rng.randrange(size)),
        "checkpoint_fsync": lambda: mock.patch("os.fsync", _full_disk),
        "checkpoint_rename": lambda: mock.patch("os.replace", _full_disk),
        "metrics_row": lambda: _cut_after("builtins.open", open, rng.randrange(40)),
        "rollout_log": lambda: mock.patch("sage_jax.io.mcap.write", _full_disk),
    }
    write = {
        "metrics_row": lambda: log.write({"iteration": 3, "success": 1.0,
                                          "note": "x" * 64}),
        "rollout_log": lambda: loop.log_rollouts(record, params,
                                                 run_dir / "rollouts" / "it.mcap", 1, 0),
    }.get(site, lambda: checkpoint.save(checkpoints, 2, tree, keep=1))
    raised = False
    with patches[site]():
        try:
            write()
        except OSError as e:
            raised = e.errno == errno.ENOSPC
    return {"site": site, "raised": raised, "stops_training": site != "rollout_log",
            "intact": _snapshot(run_dir) == before}


SITES = ("checkpoint_write", "checkpoint_fsync", "checkpoint_rename", "metrics_row",
         "rollout_log")


def summary(rows: list[dict]) -> dict:
    """Counts per corruption kind (by outcome) and per full-disk site."""
    out = {}
    for kind in CORRUPTIONS:
        mine = [r["outcome"] for r in rows if r.get("kind") == kind]
        out[kind] = {"cases": len(mine), **{o: mine.count(o) for o in
                                            ("fell_back", "harmless", "failed")}}
    for site in SITES:
        mine = [r for r in rows if r.get("site") == site]
        out[site] = {"cases": len(mine),
                     "as_expected": sum(r["raised"] == r["stops_training"] for r in mine),
                     "intact": sum(r["intact"] for r in mine)}
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=50, help="per kind and per site")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    trainer = Trainer(config.from_overrides(RUN))
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    record = loop.recorder_of(trainer)
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as scratch:
        scratch = pathlib.Path(scratch)
        for _ in range(args.cases):
            for kind in CORRUPTIONS:
                rows.append(corruption_case(kind, runner, scratch / "ckpt", rng))
            for site in SITES:
                rows.append(full_disk_case(site, runner, record, runner.params,
                                           scratch / "run", rng))
    result = {"run": RUN, "cases": args.cases, "seed": args.seed, "cpu": report.cpu_model(),
              **summary(rows), "rows": rows}
    report.save(result, args.json)
    print({k: v for k, v in result.items() if k != "rows"})
    return result


if __name__ == "__main__":
    main()
