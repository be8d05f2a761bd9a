"""Learning-curve plots from metrics.jsonl rows, and across runs:

    python -m sage_jax.io.plots runs/* --out curves.png

draws success against env steps and against training seconds for every group of runs that
differ only in their seed: the mean over seeds and a min–max band, SAGE beside the baseline.
Given a sweep's run directory (one with sweep.json), it draws that sweep's figures instead
(`sweep_figures`): a curve per setting with a band over its seeds, and heat maps of the steps
to 80 % success over the first two swept keys.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
from collections import defaultdict

import matplotlib
import numpy as np

from sage_jax.io.metrics import (
    MetricsLog,
    acted_alone,
    setting_label,
    training_seconds,
    value_text,
)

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
    mode = sage.get("reward", "concept")
    mode = mode.get("mode", "concept") if isinstance(mode, dict) else mode
    reward = "SAGE" if mode == "concept" else "sparse"
    if mode == "concept" and not sage.get("kcs", True):
        reward += " w/o L_kcs"
    return (f"{config.get('task')} {config.get('algo', {}).get('name')} {reward}"
            f" (warm-up {config.get('warmup', 'none')})")


def load_run(run_dir: pathlib.Path) -> tuple[str, list[dict]]:
    """(label, metric rows) of a run directory; a clear error if it is not one."""
    config, metrics = run_dir / "config.json", MetricsLog(run_dir / "metrics.jsonl")
    if not config.is_file() or not metrics.exists():
        raise FileNotFoundError(f"{run_dir}: not a run directory (needs config.json and "
                                "metrics.jsonl or metrics.jsonl.gz)")
    return run_label(json.loads(config.read_text())), metrics.read()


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


def sweep_figures(run_dir: str | os.PathLike, heatmap_axes: tuple[str, str] | None = None
                  ) -> list[pathlib.Path]:
    """A sweep's figures from its sweep.json and metrics.jsonl: sweep_curves.png (success vs
    env steps, one curve per setting: the mean over its seeds and a min–max band) and, with
    two or more swept keys on a product grid, sweep_heatmap.png (mean steps to 80 % over the
    first two keys, or `heatmap_axes` (swept keys by their last name, e.g. ("sigma", "rho")),
    a panel per combination of the others; blank where no seed reached 80 %)."""
    run_dir = pathlib.Path(run_dir)
    summary = json.loads((run_dir / "sweep.json").read_text())
    rows = MetricsLog(run_dir / "metrics.jsonl").read()
    by_member = defaultdict(list)
    for r in rows:
        by_member[r["member"]].append(r)
    groups = defaultdict(list)
    for m in summary["members"]:
        groups[setting_label(m["values"]) or "base"].append(by_member[m["member"]])
    curves = run_dir / "sweep_curves.png"
    compare_runs(groups, curves, run_dir.name)
    out = [curves]
    settings = summary["settings"]
    keys = list(settings[0]["values"]) if settings else []
    if heatmap_axes:
        keys = _axes_first(keys, heatmap_axes, run_dir)
    if len(keys) >= 2 and summary.get("grid", "product") == "product":
        out.append(_heatmaps(settings, keys, run_dir / "sweep_heatmap.png"))
    return out


def _axes_first(keys: list[str], axes: tuple[str, ...], run_dir: pathlib.Path) -> list[str]:
    """The swept keys with those named by `axes` (by their last name) first, in that order."""
    by_name = {k.rsplit(".", 1)[-1]: k for k in keys}
    unknown = [a for a in axes if a not in by_name]
    if unknown:
        raise ValueError(f"--heatmap-axes {' '.join(unknown)}: not swept in {run_dir} "
                         f"(swept: {', '.join(by_name)})")
    first = [by_name[a] for a in axes]
    return first + [k for k in keys if k not in first]


def _heatmaps(settings: list[dict], keys: list[str], path: pathlib.Path) -> pathlib.Path:
    """Mean steps to 80 % over keys[0] × keys[1] on one colour scale, a panel per value of
    the other keys; each cell also says how many seeds reached 80 %."""
    axes_values = [sorted({s["values"][k] for s in settings}) for k in keys[:2]]
    panels = sorted({tuple(s["values"][k] for k in keys[2:]) for s in settings})
    steps = np.full([len(panels)] + [len(v) for v in axes_values], np.nan)
    reached = np.zeros(steps.shape, int)
    seeds = np.zeros(steps.shape, int)
    for s in settings:
        p = panels.index(tuple(s["values"][k] for k in keys[2:]))
        i, j = (axes_values[n].index(s["values"][keys[n]]) for n in range(2))
        mean = s["steps_to_80"]["mean"]
        steps[p, i, j] = np.nan if mean is None else mean / 1e6
        reached[p, i, j] = s["steps_to_80"].get("reached", 0)
        seeds[p, i, j] = len(s["seeds"])
    scale = dict(vmin=np.nanmin(steps), vmax=np.nanmax(steps)) if np.isfinite(steps).any() else {}
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), squeeze=False)
    for p, (ax, rest) in enumerate(zip(axes[0], panels, strict=True)):
        image = ax.imshow(steps[p], cmap="viridis_r", origin="lower", aspect="auto", **scale)
        for (i, j), v in np.ndenumerate(steps[p]):
            label = "—" if np.isnan(v) else f"{v:.2f}"
            dark = not np.isnan(v) and v > (scale["vmin"] + scale["vmax"]) / 2
            ax.text(j, i, f"{label}\n{reached[p, i, j]}/{seeds[p, i, j]}", ha="center",
                    va="center", color="w" if dark else "k", fontsize=8)
        ax.set_xticks(range(len(axes_values[1])), [value_text(v) for v in axes_values[1]])
        ax.set_yticks(range(len(axes_values[0])), [value_text(v) for v in axes_values[0]])
        ax.set(xlabel=keys[1].split(".", 1)[1], ylabel=keys[0].split(".", 1)[1],
               title=setting_label(dict(zip(keys[2:], rest, strict=True)))
               or "steps to 80 % (M)")
        fig.colorbar(image, ax=ax, label="env steps to 80 % (M), seeds that got there")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="learning curves across runs (mean, band)")
    parser.add_argument("runs", nargs="+", type=pathlib.Path, help="run directories")
    parser.add_argument("--out", default="curves.png")
    parser.add_argument("--title", default="")
    parser.add_argument("--heatmap-axes", nargs=2, metavar=("ROWS", "COLUMNS"),
                        help="a sweep's two keys for the heat map's axes (e.g. sigma rho)")
    args = parser.parse_args(argv)
    sweeps = [r for r in args.runs if (r / "sweep.json").is_file()]
    for run_dir in sweeps:
        try:
            figures = sweep_figures(run_dir, args.heatmap_axes)
        except ValueError as e:
            raise SystemExit(str(e)) from None
        print(f"wrote {', '.join(map(str, figures))}")
    args.runs = [r for r in args.runs if r not in sweeps]
    if not args.runs:
        return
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
