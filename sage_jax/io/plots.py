"""Learning-curve plots from metrics.jsonl rows, and across runs:

    python -m sage_jax.io.plots runs/* --out curves.png

draws success against env steps and against training seconds for every group of runs that
differ only in their seed: the mean over seeds and a min–max band, SAGE beside the baseline.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
from collections import defaultdict

import matplotlib
import numpy as np

from sage_jax.io.metrics import MetricsLog, acted_alone, training_seconds

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def learning_curve(rows: list[dict], path: str | os.PathLike, title: str = "") -> None:
    """Success and mean reward against env steps, as a PNG."""
    fig, (ax_s, ax_r) = plt.subplots(1, 2, figsize=(9, 3.5))
    done = [r for r in rows if r.get("success") is not None]
    ax_s.plot([r["env_steps"] for r in done], [r["success"] for r in done])
    ax_s.set(xlabel="env steps", ylabel="episode success", ylim=(-0.02, 1.02))
    ax_r.plot([r["env_steps"] for r in rows], [r["reward/reward"] for r in rows])
    ax_r.set(xlabel="env steps", ylabel="mean reward r_t")
    for ax in (ax_s, ax_r):
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run_label(config: dict) -> str:
    """What a run is, without its seed: task, algo, reward (SAGE or sparse), warm-up."""
    sage = config.get("sage", {})
    reward = "SAGE" if sage.get("reward", "concept") == "concept" else "sparse"
    if sage.get("reward", "concept") == "concept" and not sage.get("kcs", True):
        reward += " w/o L_kcs"
    return (f"{config.get('task')} {config.get('algo', {}).get('name')} {reward}"
            f" (warm-up {config.get('warmup', 'none')})")


def load_run(run_dir: pathlib.Path) -> tuple[str, list[dict]]:
    """(label, metric rows) of a run directory; a clear error if it is not one."""
    config, metrics = run_dir / "config.json", run_dir / "metrics.jsonl"
    if not config.is_file() or not metrics.is_file():
        raise FileNotFoundError(f"{run_dir}: not a run directory (needs config.json and "
                                "metrics.jsonl)")
    return run_label(json.loads(config.read_text())), MetricsLog(metrics).read()


def _student_curve(rows: list[dict], x_key: str) -> tuple[np.ndarray, np.ndarray]:
    """(x, success) over the rows where the policy acted alone (not the expert's warm-up)."""
    seconds = training_seconds(rows)
    pts = [(r["env_steps"] if x_key == "env_steps" else t, r["success"])
           for r, t in zip(rows, seconds, strict=True) if acted_alone(r)]
    return np.array([p[0] for p in pts]), np.array([p[1] for p in pts])


def compare_runs(groups: dict[str, list[list[dict]]], path: str | os.PathLike,
                 title: str = "") -> None:
    """Success vs env steps (per group the mean over its runs on a shared grid and a min–max
    band) and vs training seconds (one line per run: compile times differ between a cold and a
    warm compilation cache), as a PNG."""
    fig, (ax_steps, ax_time) = plt.subplots(1, 2, figsize=(11, 4))
    for label, runs in sorted(groups.items()):
        curves = [c for c in (_student_curve(rows, "env_steps") for rows in runs) if len(c[0])]
        if not curves:
            continue
        grid = np.linspace(max(c[0][0] for c in curves), min(c[0][-1] for c in curves), 200)
        ys = np.stack([np.interp(grid, x, y) for x, y in curves])
        line, = ax_steps.plot(grid, ys.mean(0), label=f"{label} ×{len(curves)}")
        ax_steps.fill_between(grid, ys.min(0), ys.max(0), color=line.get_color(), alpha=0.2)
        for rows in runs:
            x, y = _student_curve(rows, "seconds")
            ax_time.plot(x, y, color=line.get_color(), alpha=0.8, lw=1)
    ax_steps.set(xlabel="env steps", ylabel="episode success", ylim=(-0.02, 1.02))
    ax_time.set(xlabel="training seconds (first iteration's compile included)",
                ylim=(-0.02, 1.02))
    for ax in (ax_steps, ax_time):
        ax.grid(alpha=0.3)
    ax_steps.legend(fontsize=7, loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="learning curves across runs (mean, band)")
    parser.add_argument("runs", nargs="+", type=pathlib.Path, help="run directories")
    parser.add_argument("--out", default="curves.png")
    parser.add_argument("--title", default="")
    args = parser.parse_args(argv)
    groups: dict[str, list[list[dict]]] = defaultdict(list)
    for run_dir in args.runs:
        try:
            label, rows = load_run(run_dir)
        except FileNotFoundError as e:
            raise SystemExit(str(e)) from None
        groups[label].append(rows)
    compare_runs(groups, args.out, args.title)
    print(f"wrote {args.out}: " + ", ".join(f"{k} ({len(v)} runs)" for k, v in groups.items()))


if __name__ == "__main__":
    main()
