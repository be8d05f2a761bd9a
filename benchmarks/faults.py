"""Reliability under kills and preemption: a small CPU run of `train.py`, killed (SIGKILL) at
random moments or stopped by SIGTERM, then continued with `resume=`; every continued run's
metrics are compared with one uninterrupted run's.

    python -m benchmarks.faults --kills 50 --terms 20 --out /tmp/faults --json faults.json

A kill lands at a uniform random moment of the run (after its `devices:` line, up to the
uninterrupted run's own length with the compilation cache warm); `--in-write K` of the kills
instead wait for a checkpoint's temporary file to appear and kill then, inside the write. Per
kill: whether `resume=` finished, whether its rows equal the uninterrupted run's (every key but
steps/s), and the iterations lost (rows written before the kill beyond the checkpoint it
resumed from). Per SIGTERM: the exit
status and whether the newest checkpoint is at the iteration it stopped after.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import select
import shutil
import signal
import subprocess
import sys
import time

from benchmarks import report
from sage_jax.io import checkpoint
from sage_jax.io.metrics import MetricsLog

ROOT = pathlib.Path(__file__).parents[1]
RUN = ["task=drawer", "algo=ppo", "warmup=none", "num_envs=4", "algo.rollout_steps=8",
       "env.episode_steps=16", "algo.epochs=1", "algo.minibatches=1", "total_steps=2048",
       "checkpoint_every=1", "rollout_log_every=0", "policy.hidden=[16]"]


def train(run_dir: pathlib.Path, *extra: str, cache: str) -> subprocess.Popen:
    """`train.py` of the benchmark's run in `run_dir`, started."""
    return subprocess.Popen([sys.executable, "train.py", *RUN, f"run_dir={run_dir}",
                             f"cache_dir={cache}", *extra], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def wait_started(proc: subprocess.Popen, timeout: float = 600) -> float:
    """Block until the run prints its `devices:` line (its config parsed, training next); the
    monotonic time then."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 1.0)
        if ready and proc.stdout.readline().startswith("devices:"):
            return time.monotonic()
        if proc.poll() is not None:
            raise RuntimeError(f"train.py exited with {proc.returncode} before training")
    raise TimeoutError("train.py did not start")


def comparable(rows: list[dict]) -> list[dict]:
    """Metric rows without their wall-clock keys."""
    return [{k: v for k, v in r.items() if k != "steps_per_s"} for r in rows]


def kill_once(run_dir: pathlib.Path, reference: list[dict], length: float, in_write: bool,
              rng: random.Random, cache: str) -> dict:
    """One SIGKILL (at a random moment, or inside a checkpoint write) and the resume."""
    proc = train(run_dir, cache=cache)
    started = wait_started(proc)
    checkpoints = run_dir / "checkpoints"
    landed_in_write = False
    if in_write:
        while proc.poll() is None:
            if checkpoints.is_dir() and any(p.suffix == ".tmp" for p in checkpoints.iterdir()):
                landed_in_write = True
                break
            time.sleep(0.0005)
    else:
        time.sleep(max(0.0, started + rng.uniform(0.0, length) - time.monotonic()))
    finished_first = proc.poll() is not None
    proc.kill()
    proc.wait()
    rows_before = len(MetricsLog(run_dir / "metrics.jsonl").read())
    kept = checkpoint.list_checkpoints(checkpoints)
    resumed_from = checkpoint.step_of(kept[-1]) if kept else 0
    leftover_tmp = checkpoints.is_dir() and any(p.suffix == ".tmp" for p in checkpoints.iterdir())
    resumed = subprocess.run([sys.executable, "train.py", f"resume={run_dir}",
                              f"cache_dir={cache}"], cwd=ROOT, capture_output=True, text=True)
    rows = MetricsLog(run_dir / "metrics.jsonl").read()
    return {"kind": "kill", "in_write": in_write,
            "landed_in_write": landed_in_write or leftover_tmp,
            "finished_before_kill": finished_first, "rows_before": rows_before,
            "resumed_from": resumed_from, "iterations_lost": max(0, rows_before - resumed_from),
            "resumed": resumed.returncode == 0 and len(rows) == len(reference),
            "identical": resumed.returncode == 0 and comparable(rows) == comparable(reference),
            "error": resumed.stderr[-300:] if resumed.returncode else None}


def term_once(run_dir: pathlib.Path, length: float, rng: random.Random, cache: str) -> dict:
    """One SIGTERM at a random moment: exit status 0 and a checkpoint at the iteration the run
    stopped after (the number of rows it wrote)."""
    proc = train(run_dir, cache=cache)
    started = wait_started(proc)
    time.sleep(max(0.0, started + rng.uniform(0.0, length) - time.monotonic()))
    finished_first = proc.poll() is not None
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=600)
    rows = MetricsLog(run_dir / "metrics.jsonl").read()
    kept = checkpoint.list_checkpoints(run_dir / "checkpoints")
    return {"kind": "term", "finished_before_signal": finished_first, "exit": proc.returncode,
            "rows": len(rows), "checkpoint": checkpoint.step_of(kept[-1]) if kept else None,
            "checkpoint_at_stop": bool(kept) and checkpoint.step_of(kept[-1]) == len(rows),
            "resume_line": "resume=" in out or finished_first}


def summary(rows: list[dict]) -> dict:
    """Counts over the kills and SIGTERMs."""
    kills = [r for r in rows if r["kind"] == "kill"]
    terms = [r for r in rows if r["kind"] == "term"]
    return {"kills": len(kills), "in_write": sum(r["landed_in_write"] for r in kills),
            "resumed": sum(r["resumed"] for r in kills),
            "identical": sum(r["identical"] for r in kills),
            "max_iterations_lost": max((r["iterations_lost"] for r in kills), default=None),
            "terms": len(terms), "term_exit_0": sum(r["exit"] == 0 for r in terms),
            "term_checkpoint_at_stop": sum(r["checkpoint_at_stop"] for r in terms)}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kills", type=int, default=50)
    parser.add_argument("--in-write", type=int, default=10,
                        help="of the kills (every 5th), this many inside a write")
    parser.add_argument("--terms", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, required=True, help="scratch run dirs")
    parser.add_argument("--cache", default=str(ROOT / ".jax_cache"))
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    shutil.rmtree(args.out, ignore_errors=True)
    train(args.out / "warm", cache=args.cache).wait()  # compiles into the cache
    reference_dir = args.out / "reference"
    proc = train(reference_dir, cache=args.cache)
    started = wait_started(proc)
    proc.wait()
    length = time.monotonic() - started  # as long as every later run takes, from its cache
    reference = MetricsLog(reference_dir / "metrics.jsonl").read()
    rows: list[dict] = []
    for i in range(max(args.kills, args.terms)):  # interleaved: a cut benchmark has both
        if i < args.kills:
            report.emit(rows, {"i": i, **kill_once(args.out / f"kill_{i}", reference, length,
                                                  i % 5 == 0 and i // 5 < args.in_write, rng,
                                                  args.cache)})
        if i < args.terms:
            report.emit(rows, {"i": i, **term_once(args.out / f"term_{i}", length, rng,
                                                   args.cache)})
        result = {"run": RUN, "reference_seconds": length, "cpu": report.cpu_model(),
                  **summary(rows), "rows": rows}
        report.save(result, args.json)  # after every case: a cut benchmark keeps its rows
    print(json.dumps({k: v for k, v in result.items() if k != "rows"}))
    return result


if __name__ == "__main__":
    main()
