"""The offline study's table (experiments/offline_study.sh): per sweep run directory (a task,
a dataset and an offline algorithm; its first setting the baseline — BC, λ_kcs = 0, or
CQL-sparse, α = 1 — and its second the SAGE variant), the final success of each arm (the mean
of its last 3 iterations' closed-loop success; mean ± 95 % interval over seeds) and the
paired difference SAGE − baseline by seed.

    python -m experiments.offline_table RUN_DIR...
    python -m experiments.offline_table --pair RUN_A RUN_B   # SAGE arm of A − SAGE arm of B

`--pair` compares two sweeps' SAGE arms (e.g. SAGE-SFT with and without a switch that is not
sweepable), paired by seed.
"""

from __future__ import annotations

import argparse
import json
import pathlib

from sage_jax.algos import config
from sage_jax.algos.population import interval_text
from sage_jax.io.metrics import mean_ci95

ARMS = {"sft": ("BC", "SAGE-SFT"), "cql": ("CQL-sparse", "SAGE-CQL")}


def line(run_dir: pathlib.Path) -> list[str]:
    """One table row of a finished sweep."""
    cfg = config.from_mapping(json.loads((run_dir / "config.json").read_text()))
    summary = json.loads((run_dir / "sweep.json").read_text())
    base, sage = summary["settings"][:2]
    names = ARMS[cfg.algo.name]
    data = "+".join(pathlib.Path(p).name for p in cfg.data)
    paired = sage["vs_first"]["final_success"]
    return [cfg.task, data, f"{names[0]} / {names[1]}", str(len(base["seeds"])),
            interval_text(base["final_success"], 1.0, 3),
            interval_text(sage["final_success"], 1.0, 3),
            f"{interval_text(paired, 1.0, 3)} ({paired['pairs']})"]


def arm_difference(run_a: pathlib.Path, run_b: pathlib.Path, setting: int = 1) -> dict:
    """The seed-by-seed difference of final success, A − B, of each sweep's `setting`-th
    setting (1: the SAGE arm); {"mean", "ci95", "pairs"}."""
    def finals(run_dir: pathlib.Path) -> dict[int, float]:
        summary = json.loads((run_dir / "sweep.json").read_text())
        values = summary["settings"][setting]["values"]
        return {m["seed"]: m["final_success"] for m in summary["members"]
                if m["values"] == values and m["final_success"] is not None}
    a, b = finals(run_a), finals(run_b)
    diffs = [a[s] - b[s] for s in sorted(a.keys() & b.keys())]
    if not diffs:
        raise ValueError(f"{run_a} and {run_b} share no seed with a final success")
    mean, half = mean_ci95(diffs)
    return {"mean": mean, "ci95": half, "pairs": len(diffs)}


def table(run_dirs: list[pathlib.Path]) -> str:
    """The Markdown table of the runs that finished (those with a sweep.json)."""
    head = ["task", "dataset", "baseline / SAGE", "seeds", "baseline final success",
            "SAGE final success", "Δ SAGE − baseline (pairs)"]
    rows = [line(d) for d in run_dirs if (d / "sweep.json").is_file()]
    out = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    return "\n".join(out + ["| " + " | ".join(r) + " |" for r in rows])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", type=pathlib.Path)
    parser.add_argument("--pair", action="store_true",
                        help="two run dirs: their SAGE arms' difference, paired by seed")
    args = parser.parse_args()
    if args.pair:
        if len(args.run_dirs) != 2:
            parser.error("--pair takes exactly two run directories")
        d = arm_difference(*args.run_dirs)
        print(f"{args.run_dirs[0]} − {args.run_dirs[1]}: {interval_text(d, 1.0, 3)} "
              f"({d['pairs']} pairs)")
    else:
        print(table(args.run_dirs))


if __name__ == "__main__":
    main()
