"""Scripted-expert success rate per task on B random instances (one episode each); for an
object with several parts also per target part. `--urdf` adds imported folders.

    python -m experiments.expert_success --batch 256 --tasks drawer drawer_close door
    python -m experiments.expert_success --batch 256 --tasks --urdf /tmp/partnet/drawer
    python -m experiments.expert_success --batch 64 --contacts full   # the whole hand collides
    python -m experiments.expert_success --batch 64 --contacts full --gripper position
    python -m experiments.expert_success --batch 64 --contacts full --impl cpp   # the C engine
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from benchmarks import report
from sage_jax import tasks
from sage_jax.algos import demos
from sage_jax.cache import use_compilation_cache


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tasks", nargs="*", default=tasks.names())
    parser.add_argument("--urdf", nargs="*", default=[], help="PartNet-Mobility style folders")
    parser.add_argument("--contacts", default="minimal", help="env.contacts: minimal or full")
    parser.add_argument("--gripper", default="binary", help="env.gripper: binary or position")
    parser.add_argument("--impl", default="jax", help="env.impl: jax or cpp (the C engine)")
    parser.add_argument("--json", default=None, help="write the rows to this file")
    args = parser.parse_args()
    use_compilation_cache()
    rows = []
    settings = {"contacts": args.contacts, "gripper": args.gripper, "impl": args.impl}
    envs = ([(n, tasks.make(n, **settings)) for n in args.tasks]
            + [(f, tasks.make_urdf(f, **settings)) for f in args.urdf])
    for name, env in envs:
        keys = jax.random.split(jax.random.PRNGKey(args.seed), args.batch)
        start = time.perf_counter()
        _, metrics = demos.run_expert(env, keys)
        solved = np.asarray(metrics["episode_success"][-1])
        row = {"task": name, **settings, "batch": args.batch, "seed": args.seed,
               "success": float(solved.mean()),
               "seconds": round(time.perf_counter() - start, 1),
               "device": jax.devices()[0].device_kind}
        parts = demos.success_by_instruction(env, keys, solved)
        if parts:
            row["by_instruction"] = {text: wins / n for text, (wins, n) in parts.items()}
        report.emit(rows, row)
    report.save(rows, args.json)


if __name__ == "__main__":
    main()
