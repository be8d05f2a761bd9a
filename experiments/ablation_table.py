"""The paper's ablation table from learning-benchmark sweeps: final success per (task, algo, arm),
mean ± std over seeds, beside the paper's, with the hand-over (the student's first row alone),
the learning curve's mean (every student row's success: where the finals saturate, the arms
still differ in how fast they got there) and the env steps to 90 % success; then each arm
against `sage` paired by seed, with the 95 % t-interval of the mean difference, since the seed
moves every arm of it together.

    python -m experiments.ablation_table experiments/results/ablation_long/s0 \
        experiments/results/ablation_long/s1

Tasks are kept apart: one table may hold several (experiments/ablation_study.sh's regimes).
Each argument is an `experiments.learning --out` folder (its summary.json and run dirs, the
arms of one seed from one shared warm-up), or the run directory of a train.py population
whose members are the arms (`sweep.sage.params`, with `sweep.sage.lambda_align` 0 for
`no_align`; docs/concept_expert.md). A run given twice, or arms of one (task, algo, seed) whose
rows name different warm-ups, are refused.
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib

import numpy as np

from benchmarks import report
from experiments.guidance_speedup import load, own_rows
from experiments.learning import student_rows
from sage_jax.algos import config, population
from sage_jax.io.metrics import MetricsLog, mean_ci95

ARMS = ("sage", "no_align", "gt_k", "gt_all")
# SAGE's ablation on drawer (paper, Table "ablation"): success rate of each arm.
PAPER = {"ppo": {"sage": 0.91, "no_align": 0.86, "gt_k": 0.94, "gt_all": 0.93},
         "grpo": {"sage": 0.79, "no_align": 0.75, "gt_k": 0.82, "gt_all": 0.84}}


def runs_of(folders: list[pathlib.Path]) -> list[dict]:
    """The runs of these sweeps (`experiments.learning` folders or population run dirs), each
    with `handover` (its first student row's success) and `curve_mean` (the mean of its
    student rows' success)."""
    runs = []
    for folder in folders:
        if (folder / "config.json").is_file():
            runs += population_runs(folder)
            continue
        for row in json.loads((folder / "summary.json").read_text()):
            metrics = MetricsLog(folder / row["run"] / "metrics.jsonl")
            if not metrics.exists():
                raise SystemExit(f"{folder}/summary.json names run {row['run']}, which has no "
                                 "metrics.jsonl")
            runs.append({**row, "folder": str(folder), **curve_of(metrics.read())})
    return runs


def curve_of(rows: list[dict]) -> dict:
    """A run's hand-over (its first student row's success) and curve mean (None without a
    student row)."""
    alone = [r["success"] for r in student_rows(rows)]
    return {"handover": alone[0] if alone else None,
            "curve_mean": float(np.mean(alone)) if alone else None}


def arm_of(cfg: config.TrainConfig) -> str:
    """The ablation arm a member's config is: what guides, and L_align on or off."""
    if cfg.sage.guidance == "estimated":
        return "sage" if cfg.sage.align and cfg.sage.lambda_align > 0 else "no_align"
    return cfg.sage.guidance


def population_runs(run_dir: pathlib.Path) -> list[dict]:
    """Each member of a train.py population as a run of its arm (`arm_of`), with the final
    success and steps to 90 % of the population's own summary; members of one seed share one
    program and RNG."""
    cfg, rows = load(run_dir)
    runs = []
    for m in population.summary(rows, cfg)["members"]:
        if m["final_success"] is None:
            continue
        runs.append({"run": f"{run_dir.name}/member-{m['member']}", "folder": str(run_dir),
                     "task": cfg.task, "algo": cfg.algo.name,
                     "variant": arm_of(config.member_config(cfg, m["member"])),
                     "seed": m["seed"], "final_success": m["final_success"],
                     "steps_to_90": m["steps_to_90"],
                     **curve_of(own_rows(cfg, rows, m["member"]))})
    return runs


def check_comparable(runs: list[dict]) -> None:
    """Exit naming the runs where a (task, algo, arm, seed) is given twice, or where the arms of
    one (task, algo, seed) started from different warm-ups (their `warmup_digest`s differ)."""
    seen, digests = {}, {}
    for r in runs:
        key = (r["task"], r["algo"], r["variant"], r["seed"])
        if key in seen:
            raise SystemExit(f"{r['run']} is given twice ({seen[key]} and {r['folder']}); "
                             "each (task, algo, arm, seed) may appear once")
        seen[key] = r["folder"]
        if r.get("warmup_digest"):
            digests.setdefault((r["task"], r["algo"], r["seed"]), {}).setdefault(
                r["warmup_digest"], []).append(r["run"])
    for (task, algo, seed), by_digest in digests.items():
        if len(by_digest) > 1:
            apart = "; ".join(f"{', '.join(names)} from {d}" for d, names in by_digest.items())
            raise SystemExit(f"{task} {algo} seed {seed}: the arms started from different "
                             f"warm-ups ({apart}); they differ in more than RL")


def tasks_of(runs: list[dict]) -> list[str]:
    """The runs' tasks in the order they first appear."""
    return list(dict.fromkeys(r["task"] for r in runs))


def table(runs: list[dict]) -> list[dict]:
    """One line per (task, algo, arm) present: its seeds, final success per seed and its mean ±
    std; the means of the hand-over and of the curve (None where a run has no student row) and
    of the steps to 90 % (None where a seed never got there)."""
    lines = []
    for task, algo, arm in itertools.product(tasks_of(runs), PAPER, ARMS):
        mine = sorted((r for r in runs
                       if (r["task"], r["algo"], r["variant"]) == (task, algo, arm)),
                      key=lambda r: r["seed"])
        if mine:
            final = np.array([r["final_success"] for r in mine])
            lines.append({"task": task, "algo": algo, "arm": arm,
                          "seeds": [r["seed"] for r in mine],
                          "final": final.tolist(), "final_mean": float(final.mean()),
                          "final_std": float(final.std()),
                          **{f"{key}_mean": mean_of([r.get(key) for r in mine])
                             for key in ("handover", "curve_mean", "steps_to_90")},
                          "paper": PAPER[algo][arm]})
    return lines


def paired(runs: list[dict]) -> list[dict]:
    """One line per (task, algo, arm other than `sage`) with a `sage` run of the same seed:
    those seeds, and the arm's final success and curve mean minus `sage`'s, per seed, their
    mean and its 95 % t-interval's half-width (None for one seed)."""
    lines = []
    for task, algo in itertools.product(tasks_of(runs), PAPER):
        ours = [r for r in runs if (r["task"], r["algo"]) == (task, algo)]
        sage = {r["seed"]: r for r in ours if r["variant"] == "sage"}
        for arm in ARMS[1:]:
            mine = sorted((r for r in ours if r["variant"] == arm and r["seed"] in sage),
                          key=lambda r: r["seed"])
            if not mine:
                continue
            line = {"task": task, "algo": algo, "arm": arm, "seeds": [r["seed"] for r in mine]}
            for key in ("final_success", "curve_mean"):
                delta = np.array([r[key] - sage[r["seed"]][key] for r in mine], dtype=float)
                mean, half = mean_ci95(delta)
                line |= {f"{key}_delta": delta.tolist(), f"{key}_delta_mean": mean,
                         f"{key}_delta_ci95": half}
            line["paper_delta"] = PAPER[algo][arm] - PAPER[algo]["sage"]
            lines.append(line)
    return lines


def mean_of(values: list) -> float | None:
    """The mean of `values`, None where one of them is None."""
    return None if not values or None in values else float(np.mean(values))


def markdown(lines: list[dict]) -> str:
    """The table as Markdown (final success to 3 decimals: converged arms differ in the third)."""
    out = ["| task | algo | arm | seeds | hand-over, student alone | final success, per seed | "
           "final, mean ± std | curve mean | steps to 90 % | paper (Open Drawer) |",
           "| --- | --- | --- | --- | ---: | --- | ---: | ---: | ---: | ---: |"]
    for x in lines:
        per_seed = " / ".join(f"{v:.3f}" for v in x["final"])
        handover = "—" if x["handover_mean"] is None else f"{100 * x['handover_mean']:.1f} %"
        curve = "—" if x["curve_mean_mean"] is None else f"{x['curve_mean_mean']:.3f}"
        to_90 = "—" if x["steps_to_90_mean"] is None else f"{x['steps_to_90_mean'] / 1e6:.2f} M"
        out.append(f"| {x['task']} | {x['algo']} | {x['arm']} | {len(x['seeds'])} | {handover} | "
                   f"{per_seed} | "
                   f"{x['final_mean']:.3f} ± {x['final_std']:.3f} | {curve} | {to_90} | "
                   f"{x['paper']:.2f} |")
    return "\n".join(out)


def points(delta: float, sign: str = "+") -> str:
    """A success difference in points to one decimal, signed (never "-0.0")."""
    return f"{round(100 * delta, 1) + 0.0:{sign}.1f}"


def paired_markdown(lines: list[dict]) -> str:
    """The paired differences as Markdown, in points of success (signed, one decimal): the
    mean ± its 95 % half-width."""
    out = ["| task | algo | arm − sage | seeds | final, per seed | final, mean ± 95 % | "
           "curve mean, mean ± 95 % | paper (Open Drawer) |",
           "| --- | --- | --- | --- | --- | ---: | ---: | ---: |"]
    for x in lines:
        per_seed = " / ".join(points(v) for v in x["final_success_delta"])
        spread = {key: points(x[f"{key}_delta_mean"]) + (
            "" if x[f"{key}_delta_ci95"] is None else f" ± {points(x[f'{key}_delta_ci95'], '')}")
                  for key in ("final_success", "curve_mean")}
        out.append(f"| {x['task']} | {x['algo']} | {x['arm']} | {len(x['seeds'])} | {per_seed} | "
                   f"{spread['final_success']} | {spread['curve_mean']} | "
                   f"{100 * x['paper_delta']:+.0f} |")
    return "\n".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=pathlib.Path)
    parser.add_argument("--json", help="also write the lines here")
    args = parser.parse_args()
    runs = runs_of(args.folders)
    check_comparable(runs)
    lines, pairs = table(runs), paired(runs)
    print(markdown(lines))
    if pairs:
        print("\nEach arm minus `sage` of the same seed, in points of success:\n")
        print(paired_markdown(pairs))
    report.save({"arms": lines, "paired": pairs}, args.json)


if __name__ == "__main__":
    main()
