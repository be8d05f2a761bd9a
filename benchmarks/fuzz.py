"""Fuzzed inputs: mutations of a valid URDF folder (its `mobility.urdf`, an OBJ mesh,
`semantics.txt`), of an MCAP rollout log, of a checkpoint and of Hydra values, each loaded the
way the project loads it. Every case must either load or raise the project's own error naming
the file or key (UrdfError, McapLogError, CheckpointError, ConfigError); any other exception is
a crash, and a case running past `--timeout` seconds a hang.

    python -m benchmarks.fuzz --cases 200 --seed 0 --json fuzz.json

Mutations: a span of bytes deleted, duplicated or overwritten with random bytes, a number
replaced by an edge value (nan, inf, -1, 0, 1e30, an empty string), a line deleted or repeated;
the file truncated.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import pathlib
import random
import re
import shutil
import signal
import tempfile
import traceback
from collections.abc import Callable

import numpy as np

from benchmarks import report

EDGE_NUMBERS = ("nan", "inf", "-inf", "-1", "0", "1e30", "-1e30", "", "1e-30", "x")
_NUMBER = re.compile(rb"-?\d+(\.\d+)?(e-?\d+)?")


class Hang(Exception):
    """A case ran past its time."""


def mutate(data: bytes, rng: random.Random) -> bytes:
    """One random mutation of a file's bytes."""
    if not data:
        return bytes(rng.randrange(256) for _ in range(8))
    i = rng.randrange(len(data))
    j = min(len(data), i + rng.randint(1, 64))
    kind = rng.choice(("delete", "duplicate", "overwrite", "number", "line", "truncate"))
    if kind == "delete":
        return data[:i] + data[j:]
    if kind == "duplicate":
        return data[:j] + data[i:j] + data[j:]
    if kind == "overwrite":
        return data[:i] + bytes(rng.randrange(256) for _ in range(j - i)) + data[j:]
    if kind == "number":
        numbers = list(_NUMBER.finditer(data))
        if numbers:
            m = rng.choice(numbers)
            return data[:m.start()] + rng.choice(EDGE_NUMBERS).encode() + data[m.end():]
    if kind == "line":
        lines = data.split(b"\n")
        k = rng.randrange(len(lines))
        lines[k:k + 1] = [] if rng.random() < 0.5 else [lines[k], lines[k]]
        return b"\n".join(lines)
    return data[:i]


@contextlib.contextmanager
def time_limit(seconds: float):
    """Hang after `seconds` (SIGALRM; main thread)."""
    def _raise(signum, frame):
        raise Hang()
    previous = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def project_errors() -> tuple[type[Exception], ...]:
    """The project's own errors: a clean refusal."""
    from sage_jax.algos.config import ConfigError
    from sage_jax.io.checkpoint import CheckpointError
    from sage_jax.io.mcap import McapLogError
    from sage_jax.sim.urdf import UrdfError
    from sage_jax.tasks import TaskError
    return ConfigError, CheckpointError, McapLogError, UrdfError, TaskError


def _urdf_kind(file_name: str) -> Callable[[pathlib.Path, random.Random, pathlib.Path], None]:
    """A case: one file of a valid PartNet-style folder mutated, the folder imported."""
    def case(seed_dir: pathlib.Path, rng: random.Random, scratch: pathlib.Path) -> None:
        from sage_jax import tasks
        folder = scratch / "object"
        shutil.copytree(seed_dir / "urdf", folder)
        target = folder / file_name
        target.write_bytes(mutate(target.read_bytes(), rng))
        tasks.make_urdf(str(folder))
    return case


def _mcap_case(seed_dir: pathlib.Path, rng: random.Random, scratch: pathlib.Path) -> None:
    from sage_jax.io import mcap
    path = scratch / "log.mcap"
    path.write_bytes(mutate((seed_dir / "log.mcap").read_bytes(), rng))
    mcap.read(path)


def _checkpoint_case(seed_dir: pathlib.Path, rng: random.Random, scratch: pathlib.Path) -> None:
    from sage_jax.io import checkpoint
    path = scratch / "ckpt_00000001.npz"
    path.write_bytes(mutate((seed_dir / "ckpt_00000001.npz").read_bytes(), rng))
    checkpoint.load(path, {"a": np.zeros(6, np.float32), "b": np.zeros((2, 2))})


HYDRA_KEYS = ("num_envs", "total_steps", "seed", "task", "algo", "warmup",
              "sage.reward.sigma", "sage.reward.alpha", "sage.reward.mode", "sage.lambda_kcs",
              "algo.learning_rate", "algo.group_size", "env.episode_steps", "sweep.seeds",
              "sweep.reward.sigma", "sweep.grid", "policy.hidden", "run.devices", "nope.key")
HYDRA_VALUES = ("-1", "0", "nan", "inf", "1e30", "abc", "[1,0.1]", "[]", "null", "true",
                "''", "[1,[2]]", "{a: 1}", "1,2", "drawer", "ppo", "0.5")


def _hydra_case(seed_dir: pathlib.Path, rng: random.Random, scratch: pathlib.Path) -> None:
    from sage_jax.algos import config
    overrides = [f"{rng.choice(HYDRA_KEYS)}={rng.choice(HYDRA_VALUES)}"
                 for _ in range(rng.randint(1, 3))]
    config.from_overrides(overrides)


KINDS: dict[str, Callable] = {"urdf": _urdf_kind("mobility.urdf"),
                              "obj": _urdf_kind("textured_objs/drawer_front.obj"),
                              "semantics": _urdf_kind("semantics.txt"),
                              "mcap": _mcap_case, "checkpoint": _checkpoint_case,
                              "hydra": _hydra_case}


def seed_inputs(directory: pathlib.Path) -> pathlib.Path:
    """The valid inputs the mutations start from, written into `directory`."""
    from sage_jax.io import checkpoint, mcap
    from tests.sim import partnet_folders

    partnet_folders.cabinet_with_drawer(directory / "urdf")
    checkpoint.save(directory, 1, {"a": np.arange(6, dtype=np.float32), "b": np.ones((2, 2))})
    mcap.write(directory / "log.mcap", _tiny_recording())
    return directory


def _tiny_recording():
    """A two-env, three-step rollout log of one box."""
    from sage_jax.io import mcap
    steps, envs = 3, 2
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (steps, envs, 1))
    return mcap.Recording(
        control_dt=0.05,
        steps={"tcp_pos": np.zeros((steps, envs, 3)), "tcp_quat": quat,
               "geom_pos": np.zeros((steps, envs, 1, 3)), "geom_quat": quat[:, :, None],
               "reward": np.zeros((steps, envs))},
        concept={"p_k0": np.zeros(envs)},
        scene=mcap.Scene(names=("box",), types=("box",), rgba=np.ones((1, 4)),
                         sizes=np.full((envs, 1, 3), 0.1)))


def _where(e: Exception) -> str:
    """The deepest frame of the project's own code an exception passed, as file:line."""
    frames = [f for f in traceback.extract_tb(e.__traceback__) if "sage_jax" in f.filename]
    last = (frames or traceback.extract_tb(e.__traceback__))[-1]
    return f"{pathlib.Path(last.filename).name}:{last.lineno}"


def run(kinds: list[str], cases: int, seed: int, timeout: float) -> dict:
    """Counts per kind: cases, loaded, clean errors, crashes (with their first messages), hangs."""
    clean = project_errors()
    counts = {k: collections.Counter() for k in kinds}
    crashes: dict[str, list[str]] = collections.defaultdict(list)
    with tempfile.TemporaryDirectory() as tmp:
        seeds = seed_inputs(pathlib.Path(tmp) / "seed")
        for kind in kinds:
            rng = random.Random(f"{seed}-{kind}")
            for i in range(cases):
                scratch = pathlib.Path(tmp) / f"{kind}_{i}"
                scratch.mkdir()
                outcome = "loaded"
                try:
                    with time_limit(timeout):
                        KINDS[kind](seeds, rng, scratch)
                except clean:
                    outcome = "clean_error"
                except Hang:
                    outcome = "hang"
                except Exception as e:  # noqa: BLE001 - what the fuzz counts
                    outcome = "crash"
                    crashes[kind].append(f"{type(e).__name__}: {str(e)[:160]} "
                                         f"({_where(e)})")
                counts[kind]["cases"] += 1
                counts[kind][outcome] += 1
                shutil.rmtree(scratch, ignore_errors=True)
    return {k: {"cases": c["cases"], "loaded": c["loaded"], "clean_errors": c["clean_error"],
                "crashes": c["crash"], "hangs": c["hang"], "crash_messages": crashes[k][:5]}
            for k, c in counts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kinds", nargs="+", default=list(KINDS), choices=list(KINDS))
    parser.add_argument("--cases", type=int, default=200, help="per kind")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds per case")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    result = run(args.kinds, args.cases, args.seed, args.timeout)
    for kind, row in result.items():
        print(json.dumps({"kind": kind, **row}), flush=True)
    report.save(result, args.json)


if __name__ == "__main__":
    main()
