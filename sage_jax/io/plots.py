"""Learning-curve plots from metrics.jsonl rows."""

from __future__ import annotations

import os

import matplotlib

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
