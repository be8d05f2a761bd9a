"""Scripted-expert success rate per task on B random instances (one episode each).

    python benchmarks/expert_success.py --batch 256 --tasks drawer drawer_close door
"""

from __future__ import annotations

import argparse
import json
import time

import jax

from sage_jax.algos import demos
from sage_jax.sim import tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tasks", nargs="+", default=tasks.names())
    parser.add_argument("--json", default=None, help="write the rows to this file")
    args = parser.parse_args()
    jax.config.update("jax_compilation_cache_dir", ".jax_cache")
    rows = []
    for name in args.tasks:
        env = tasks.make(name)
        keys = jax.random.split(jax.random.PRNGKey(args.seed), args.batch)
        start = time.perf_counter()
        rate = float(demos.expert_success_rate(env, keys))
        row = {"task": name, "batch": args.batch, "seed": args.seed, "success": rate,
               "seconds": round(time.perf_counter() - start, 1),
               "device": jax.devices()[0].device_kind}
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
