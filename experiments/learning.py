"""Learning benchmark: train every (task, algo, variant, seed) combination with train.py's own
config (Hydra compose of sage_jax/configs, the same overrides), and summarise env steps and
wall-clock seconds to 80 % / 90 % success, final success and steady training throughput.

    python -m experiments.learning --tasks drawer door --algos grpo ppo \
        --variants concept sparse --seeds 0 1 2 --out experiments/results/learning \
        --set num_envs=4096 total_steps=8000000 warmup=sft

`concept` is SAGE (concept reward + L_kcs); `sparse` is the baseline (success reward, no
L_kcs). The paper's ablation (VLA on the camera, with a concept expert: add
`--set policy.kind=vla env.camera=true sage.expert=<dir>`) is `sage` (estimated P_s and
P_k^t, L_align), `no_align`, `gt_k` (the simulator's P_k^t) and `gt_all` (the simulator's P_s
and P_k^t). `--shared-warmup` runs the warm-up once per (task, algo, seed), as the first
variant's, into <out>/<task>-<algo>-warmup-s<seed>/, and starts every variant's RL from it
(`warmup_from`): the arms then differ in RL alone. Each arm's row records its warm-up
checkpoint's digest; an arm is refused a warm-up other than its finished siblings' (a lost one
is run again under them only with `deterministic=true`: a GPU warm-up run twice differs).
Success is counted only where the student acts alone (RL rows, or warm-up rows with β = 0),
never while the expert drives. Writes <out>/<task>-<algo>-<variant>-s<seed>/ (the run dir:
metrics.jsonl, config.json) and <out>/summary.json; prints one JSON line per run. A run already
in summary.json with the same config (its overrides in any order) is skipped, and a cut one
goes on from its last checkpoint (`--checkpoint-every`; started again where its config or
warm-up differs): a cut sweep, run again, goes on where it stopped. An override
`ALGO:key=value` in `--set` applies to that algo's runs only (`ppo:algo.rollout_steps=100`).
`--jobs N` runs the (task, algo, seed) groups as N processes side by side (one accelerator
shared), seed by seed, so that a later seed's compiles come from the cache.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import fcntl
import functools
import hashlib
import itertools
import json
import os
import pathlib
import shutil
import subprocess
import sys
import time

import jax
import numpy as np
from omegaconf.errors import OmegaConfBaseException

from sage_jax.algos import config, loop
from sage_jax.algos.config import ONLINE_ALGOS
from sage_jax.cache import use_compilation_cache
from sage_jax.io import checkpoint
from sage_jax.io.metrics import acted_alone, steps_to, training_seconds

_CONCEPT = ["sage.reward.mode=concept", "sage.kcs=true"]
VARIANTS = {"concept": _CONCEPT,
            "sparse": ["sage.reward.mode=sparse", "sage.kcs=false"],
            "sage": [*_CONCEPT, "sage.params=estimated", "sage.align=true"],
            "no_align": [*_CONCEPT, "sage.params=estimated", "sage.align=false"],
            "gt_k": [*_CONCEPT, "sage.params=gt_k", "sage.align=true"],
            "gt_all": [*_CONCEPT, "sage.params=gt_all", "sage.align=true"]}


def student_rows(rows: list[dict]) -> list[dict]:
    """Rows whose success is the policy's own (not the expert's during the warm-up)."""
    return [r for r in rows if acted_alone(r)]


def summarise(rows: list[dict], launch_seconds: float) -> dict:
    """Steps and wall-clock seconds since launch (construction and compiles included) to 80 %
    and 90 % success, final success, steady RL steps/s."""
    for r, seconds in zip(rows, training_seconds(rows), strict=True):
        r["wall_s"] = launch_seconds + seconds
    rl = [r for r in rows if r.get("warmup", 0.0) == 0.0]
    steady = rl[len(rl) // 2:] or rows[len(rows) // 2:]
    tail = student_rows(rows)[-3:]
    tracking = [r["reward/tracking_error"] for r in tail if "reward/tracking_error" in r]
    return {
        "steps_to_80": steps_to(rows, 0.8),
        "steps_to_90": steps_to(rows, 0.9),
        "seconds_to_80": steps_to(rows, 0.8, "wall_s"),
        "seconds_to_90": steps_to(rows, 0.9, "wall_s"),
        "final_success": float(np.mean([r["success"] for r in tail])) if tail else None,
        # |P_k^t tracked − simulated| / joint range, per step, over the last student rows.
        "final_tracking_error": float(np.mean(tracking)) if tracking else None,
        "env_steps": rows[-1]["env_steps"],
        "wall_s": rows[-1]["wall_s"],
        "first_iteration_s": rows[0]["wall_s"] - launch_seconds,
        "steady_steps_per_s": float(np.median([r["steps_per_s"] for r in steady])),
    }


def for_algo(extra: list[str], algo: str) -> list[str]:
    """The overrides of `extra` for `algo`'s runs: the unprefixed ones, and those prefixed with
    its name (`ppo:algo.rollout_steps=100`) without the prefix."""
    kept = []
    for item in extra:
        prefix, override = algo_prefix(item)
        if prefix is None or prefix == algo:
            kept.append(override)
    return kept


def algo_prefix(item: str) -> tuple[str | None, str]:
    """(the algo an override is prefixed with, or None; the override without it)."""
    prefix, colon, override = item.partition(":")
    if not colon or "=" in prefix:  # no prefix (a value may hold a colon)
        return None, item
    return prefix, override


def run_overrides(task: str, algo: str, variant: str, seed: int, extra: list[str]
                  ) -> list[str]:
    """train.py's overrides for one (task, algo, variant, seed) run, then those of `extra`
    for its algo (`for_algo`)."""
    return [f"task={task}", f"algo={algo}", f"seed={seed}", *VARIANTS[variant],
            *for_algo(extra, algo)]


def finished(summary: list[dict], name: str, overrides: list[str]) -> bool:
    """Whether `summary` holds run `name`, run with the config of these overrides (the same
    list, or one that resolves to the same config: the same overrides in another order)."""
    return any(s["run"] == name and (s["overrides"] == overrides
                                     or same_config(tuple(s["overrides"]), tuple(overrides)))
               for s in summary)


def _current(override: str) -> str:
    """An override as today's config spells it (`sage.reward=MODE`, of rows recorded before the
    reward had its own section, is `sage.reward.mode=MODE`)."""
    key, _, value = override.partition("=")
    return f"sage.reward.mode={value}" if key == "sage.reward" else override


@functools.cache
def _config_text(overrides: tuple[str, ...]) -> str | None:
    """The resolved config of these overrides as sorted JSON; None where they do not compose
    (a row of a key since removed)."""
    try:
        return json.dumps(config.resolved([_current(o) for o in overrides]), sort_keys=True)
    except (config.ConfigError, OmegaConfBaseException):
        return None


def same_config(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
    """Whether two override lists resolve to the same train.py config."""
    text = _config_text(a)
    return text is not None and text == _config_text(b)


def shared_warmup(run_dir: pathlib.Path, overrides: list[str], started: list[str]
                  ) -> pathlib.Path:
    """Run the warm-up of these overrides' config into `run_dir`, checkpointed at its end,
    unless a run there already holds that checkpoint (a cut one is started again); the path of
    that checkpoint. Refused where the arms `started` began from an earlier warm-up there whose
    checkpoint is gone, unless the run is `deterministic`: a GPU warm-up run again is otherwise
    not the same one, and they would no longer differ in RL alone."""
    resolved = config.resolved(overrides)
    cfg = config.from_mapping(resolved)
    final = checkpoint.path_of(run_dir / "checkpoints", cfg.sft.iterations)
    if final.is_file():
        return final
    if started and not resolved.get("deterministic", False):
        raise SystemExit(
            f"experiments.learning: {', '.join(started)} started from the warm-up in {run_dir}, "
            f"whose checkpoint {final} is gone; a new warm-up would not be the same one. "
            f"Put that checkpoint back, or take those rows out of its summary.json to run "
            f"them again from a new warm-up (with deterministic=true it is run again as it was).")
    shutil.rmtree(run_dir, ignore_errors=True)
    use_compilation_cache(resolved["cache_dir"])
    warmup = dataclasses.replace(cfg.run, checkpoint_every=cfg.sft.iterations,
                                 max_iterations=cfg.sft.iterations)
    loop.run(dataclasses.replace(cfg, run=warmup), run_dir, progress=False, plot=False)
    return final


def started_from(summary: list[dict], warm_dir: pathlib.Path) -> list[dict]:
    """The rows of `summary` whose RL started from the warm-up in `warm_dir`."""
    return [s for s in summary if f"warmup_from={warm_dir}" in s["overrides"]]


def file_digest(path: pathlib.Path) -> str:
    """The first 16 hex digits of the file's SHA-256: which warm-up an arm started from."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def same_warmup(summary: list[dict], name: str, warm_dir: pathlib.Path, overrides: list[str]
                ) -> str:
    """Run (or find) the shared warm-up in `warm_dir` for run `name` and return its checkpoint's
    digest; exit where other arms of `summary` started from another one (theirs differs)."""
    started = [s for s in started_from(summary, warm_dir) if s["run"] != name]
    digest = file_digest(shared_warmup(warm_dir, overrides, [s["run"] for s in started]))
    other = [s["run"] for s in started if s.get("warmup_digest", digest) != digest]
    if other:
        raise SystemExit(f"experiments.learning: {', '.join(other)} started from another warm-up "
                         f"than the one now in {warm_dir} ({digest}); take their rows out of "
                         f"its summary.json to run them again from this one.")
    return digest


def resumable(run_dir: pathlib.Path, resolved: dict, warmup_digest: str | None) -> bool:
    """Whether a cut run in `run_dir` can go on from its last checkpoint: it has one, it ran
    this same resolved config, and it started from the warm-up of this digest (if shared)."""
    config, started = run_dir / "config.json", run_dir / "warmup_digest"
    return (bool(checkpoint.list_checkpoints(run_dir / "checkpoints")) and config.is_file()
            and _same_run(json.loads(config.read_text()), resolved)
            and (warmup_digest is None
                 or started.is_file() and started.read_text() == warmup_digest))


def _same_run(saved: dict, resolved: dict) -> bool:
    """Whether a run's config.json and this resolved config are one TrainConfig."""
    try:
        return config.from_mapping(saved) == config.from_mapping(resolved)
    except config.ConfigError:  # a config.json of keys since removed
        return False


def benchmark_run(out: pathlib.Path, name: str, overrides: list[str],
                  warm_dir: pathlib.Path | None, warmup_digest: str | None = None,
                  checkpoint_every: int | None = None) -> dict:
    """Train one run into out/name from its overrides (RL from `warm_dir`'s warm-up, of
    `warmup_digest`, if given), checkpointed every `checkpoint_every` iterations (None: never);
    a cut run of the same config and warm-up goes on from its last checkpoint, any other is
    started again. Its device and summary (launch seconds: this process's, and wall-clock from
    there counts only the iterations run in it)."""
    run_dir = out / name
    resolved = config.resolved(overrides)
    resume = resumable(run_dir, resolved, warmup_digest)
    if not resume:
        shutil.rmtree(run_dir, ignore_errors=True)  # a cut run's rows would be appended to
        if warmup_digest:
            run_dir.mkdir(parents=True)
            (run_dir / "warmup_digest").write_text(warmup_digest)
    use_compilation_cache(resolved["cache_dir"])
    start = time.perf_counter()
    cfg = config.from_mapping(resolved)
    done = (checkpoint.step_of(checkpoint.newest_good(run_dir / "checkpoints")[0]) if resume
            else cfg.sft.iterations if warm_dir else 0)  # iterations this process does not run
    keep = dataclasses.replace(cfg.run, checkpoint_every=checkpoint_every or 0,
                               keep_checkpoints=1, resume=str(run_dir) if resume else None,
                               warmup_from=None if resume else (warm_dir and str(warm_dir)))
    rows = loop.run(dataclasses.replace(cfg, run=keep), run_dir, progress=False, plot=False)
    seconds = training_seconds(rows)
    own = seconds[-1] - (seconds[done - 1] if done else 0.0)
    launch = time.perf_counter() - start - own
    return {"device": jax.devices()[0].device_kind, **summarise(rows, launch),
            **({"resumed_at": done} if resume else {})}


def read_summary(summary_path: pathlib.Path) -> list[dict]:
    """The rows of a sweep's summary file ([] before its first run)."""
    return json.loads(summary_path.read_text()) if summary_path.exists() else []


def record(summary_path: pathlib.Path, row: dict) -> None:
    """Put `row` into the summary file in place of any earlier row of its run, holding a lock
    on its folder: the processes of one sweep (`--jobs`) share the file."""
    folder = os.open(summary_path.parent, os.O_RDONLY)
    try:
        fcntl.flock(folder, fcntl.LOCK_EX)
        summary = [s for s in read_summary(summary_path) if s["run"] != row["run"]] + [row]
        partial = summary_path.with_suffix(".partial")
        partial.write_text(json.dumps(summary, indent=1))
        partial.replace(summary_path)
    finally:
        os.close(folder)  # and with it the lock


def groups(tasks: list[str], algos: list[str], seeds: list[int]) -> list[tuple[str, str, int]]:
    """The (task, algo, seed) groups, seed-major: the first seed's compiles serve the later."""
    return [(task, algo, seed) for seed, task, algo in itertools.product(seeds, tasks, algos)]


def group_command(args: argparse.Namespace, task: str, algo: str, seed: int) -> list[str]:
    """This benchmark's command line for one (task, algo, seed) group, in one process."""
    return [sys.executable, "-m", "experiments.learning", "--tasks", task, "--algos", algo,
            "--seeds", str(seed), "--variants", *args.variants, "--out", args.out,
            "--checkpoint-every", str(args.checkpoint_every),
            *(["--shared-warmup"] if args.shared_warmup else []), "--set", *args.set]


def run_side_by_side(commands: dict[str, list[str]], jobs: int) -> None:
    """Run the named commands, `jobs` at a time; exit naming those that failed."""
    with concurrent.futures.ThreadPoolExecutor(jobs) as pool:
        codes = dict(zip(commands, pool.map(lambda c: subprocess.run(c).returncode,
                                            commands.values()), strict=True))
    failed = [name for name, code in codes.items() if code]
    if failed:
        raise SystemExit(f"experiments.learning: these groups failed: {', '.join(failed)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["drawer"])
    parser.add_argument("--algos", nargs="+", default=["grpo"], choices=ONLINE_ALGOS)
    parser.add_argument("--variants", "--rewards", nargs="+", default=["concept", "sparse"],
                        choices=sorted(VARIANTS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--set", nargs="*", default=[],
                        help="more train.py overrides; ALGO:key=value for one algo's runs")
    parser.add_argument("--out", default="experiments/results/learning")
    parser.add_argument("--shared-warmup", action="store_true",
                        help="one warm-up per (task, algo, seed), shared by the variants")
    parser.add_argument("--checkpoint-every", type=int, default=5,
                        help="iterations between a run's checkpoints; a cut run goes on from "
                             "its last")
    parser.add_argument("--jobs", type=int, default=1,
                        help="(task, algo, seed) groups run side by side, as processes")
    args = parser.parse_args()
    for flag, value in (("--jobs", args.jobs), ("--checkpoint-every", args.checkpoint_every)):
        if value < 1:
            parser.error(f"{flag} must be at least 1, got {value}")
    for item in args.set:
        prefix = algo_prefix(item)[0]
        if prefix is not None and prefix not in ONLINE_ALGOS:
            parser.error(f"--set {item}: '{prefix}' is no algo; allowed prefixes: "
                         f"{', '.join(sorted(ONLINE_ALGOS))}")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.jobs > 1:
        run_side_by_side({f"{task}-{algo}-s{seed}": group_command(args, task, algo, seed)
                          for task, algo, seed in groups(args.tasks, args.algos, args.seeds)},
                         args.jobs)
        return
    summary_path = out / "summary.json"
    summary = read_summary(summary_path)
    for task, algo, variant, seed in itertools.product(args.tasks, args.algos, args.variants,
                                                       args.seeds):
        name = f"{task}-{algo}-{variant}-s{seed}"
        overrides = run_overrides(task, algo, variant, seed, args.set)
        warm_dir = out / f"{task}-{algo}-warmup-s{seed}" if args.shared_warmup else None
        if warm_dir:
            overrides.append(f"warmup_from={warm_dir}")
        if finished(summary, name, overrides):
            continue
        row = {"run": name, "task": task, "algo": algo, "variant": variant, "seed": seed,
               "overrides": overrides}
        if warm_dir:
            first_arm = run_overrides(task, algo, args.variants[0], seed, args.set)
            row["warmup_digest"] = same_warmup(summary, name, warm_dir, first_arm)
        row |= benchmark_run(out, name, overrides, warm_dir, row.get("warmup_digest"),
                             args.checkpoint_every)
        record(summary_path, row)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
