"""The paper's ablation table from learning-benchmark sweeps: final success per (algo, arm),
mean ± std over seeds, beside the paper's, with the hand-over (the student's first row alone).

    python -m benchmarks.ablation_table benchmarks/results/ablation_shared/grpo \
        benchmarks/results/ablation_shared/ppo

Each argument is a `benchmarks.learning --out` folder (its summary.json and run dirs). A run
given twice, or arms of one (algo, seed) whose rows name different warm-ups, are refused.
"""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

from benchmarks import report
from benchmarks.learning import student_rows
from sage_jax.io.metrics import MetricsLog

ARMS = ("sage", "no_align", "gt_k", "gt_all")
# SAGE's ablation on drawer (paper, Table "ablation"): success rate of each arm.
PAPER = {"ppo": {"sage": 0.91, "no_align": 0.86, "gt_k": 0.94, "gt_all": 0.93},
         "grpo": {"sage": 0.79, "no_align": 0.75, "gt_k": 0.82, "gt_all": 0.84}}


def runs_of(folders: list[pathlib.Path]) -> list[dict]:
    """The summary rows of these sweeps, each with `handover`: its first student row's success."""
    runs = []
    for folder in folders:
        for row in json.loads((folder / "summary.json").read_text()):
            metrics = folder / row["run"] / "metrics.jsonl"
            if not metrics.is_file():
                raise SystemExit(f"{folder}/summary.json names run {row['run']}, which has no "
                                 "metrics.jsonl")
            first = student_rows(MetricsLog(metrics).read())[:1]
            runs.append({**row, "folder": str(folder),
                         "handover": first[0]["success"] if first else None})
    return runs


def check_comparable(runs: list[dict]) -> None:
    """Exit naming the runs where an (algo, arm, seed) is given twice, or where the arms of one
    (algo, seed) started from different warm-ups (their `warmup_digest`s differ)."""
    seen, digests = {}, {}
    for r in runs:
        key = (r["algo"], r["variant"], r["seed"])
        if key in seen:
            raise SystemExit(f"{r['run']} is given twice ({seen[key]} and {r['folder']}); "
                             "each (algo, arm, seed) may appear once")
        seen[key] = r["folder"]
        if r.get("warmup_digest"):
            digests.setdefault((r["algo"], r["seed"]), {}).setdefault(
                r["warmup_digest"], []).append(r["run"])
    for (algo, seed), by_digest in digests.items():
        if len(by_digest) > 1:
            apart = "; ".join(f"{', '.join(names)} from {d}" for d, names in by_digest.items())
            raise SystemExit(f"{algo} seed {seed}: the arms started from different warm-ups "
                             f"({apart}); they differ in more than RL")


def table(runs: list[dict]) -> list[dict]:
    """One line per (algo, arm) present: its seeds, final success per seed and its mean ± std,
    the hand-over's mean (None where a run has no student row)."""
    lines = []
    for algo in PAPER:
        for arm in ARMS:
            mine = sorted((r for r in runs if r["algo"] == algo and r["variant"] == arm),
                          key=lambda r: r["seed"])
            if not mine:
                continue
            final = np.array([r["final_success"] for r in mine])
            handover = [r["handover"] for r in mine]
            lines.append({"algo": algo, "arm": arm, "seeds": [r["seed"] for r in mine],
                          "final": final.tolist(), "final_mean": float(final.mean()),
                          "final_std": float(final.std()),
                          "handover_mean": None if None in handover
                          else float(np.mean(handover)),
                          "paper": PAPER[algo][arm]})
    return lines


def markdown(lines: list[dict]) -> str:
    """The table as Markdown."""
    out = ["| algo | arm | seeds | hand-over, student alone | final success, per seed | "
           "final, mean ± std | paper |", "| --- | --- | --- | ---: | --- | ---: | ---: |"]
    for x in lines:
        per_seed = " / ".join(f"{v:.2f}" for v in x["final"])
        handover = "—" if x["handover_mean"] is None else f"{100 * x['handover_mean']:.1f} %"
        out.append(f"| {x['algo']} | {x['arm']} | {len(x['seeds'])} | {handover} | {per_seed} | "
                   f"{x['final_mean']:.2f} ± {x['final_std']:.2f} | {x['paper']:.2f} |")
    return "\n".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=pathlib.Path)
    parser.add_argument("--json", help="also write the lines here")
    args = parser.parse_args()
    runs = runs_of(args.folders)
    check_comparable(runs)
    lines = table(runs)
    print(markdown(lines))
    report.save(lines, args.json)


if __name__ == "__main__":
    main()
