"""Per-iteration metrics as JSON lines (one object a line), resumable."""

from __future__ import annotations

import json
import math
import os
import pathlib


def _clean(value):
    value = float(value)
    return None if math.isnan(value) or math.isinf(value) else value


class MetricsLog:
    """Appends one JSON object per iteration to `path`; `truncate(n)` keeps iterations < n."""

    def __init__(self, path: str | os.PathLike):
        self.path = pathlib.Path(path)

    def write(self, row: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a") as f:
            f.write(json.dumps({k: _clean(v) if not isinstance(v, str) else v
                                for k, v in row.items()}) + "\n")

    def read(self) -> list[dict]:
        if not self.path.exists():
            return []
        return [json.loads(line) for line in self.path.read_text().splitlines() if line]

    def truncate(self, iterations: int) -> None:
        """Drop rows from iteration `iterations` on (work lost since the last checkpoint)."""
        rows = [r for r in self.read() if r["iteration"] < iterations]
        self.path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def training_seconds(rows: list[dict]) -> list[float]:
    """Cumulative seconds of training after each row (each iteration's env steps over its
    steps/s; the first includes its compile)."""
    total, prev, out = 0.0, 0, []
    for r in rows:
        total += (r["env_steps"] - prev) / r["steps_per_s"]
        prev = r["env_steps"]
        out.append(total)
    return out


def acted_alone(row: dict) -> bool:
    """Whether a row's success is the policy's own: it has one, and the expert did not drive
    (RL rows, or warm-up rows with β = 0)."""
    return row.get("success") is not None and row.get("sft_beta", 0.0) == 0.0
