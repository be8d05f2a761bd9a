"""Per-iteration metrics as JSON lines (one object a line), resumable; what a run reached (steps
to a success level, a mean with its 95 % interval)."""

from __future__ import annotations

import gzip
import json
import math
import os
import pathlib

import numpy as np


def _clean(value):
    value = float(value)
    return None if math.isnan(value) or math.isinf(value) else value


class MetricsLog:
    """Appends one JSON object per iteration to `path`; `truncate(n)` keeps iterations < n. A
    failed append (a full disk) leaves the file as it was; a last line cut short by a kill is
    not read. A finished run kept with its rows gzipped (`<path>.gz` beside no `path`, as the
    results files keep theirs) reads the same."""

    def __init__(self, path: str | os.PathLike):
        self.path = pathlib.Path(path)

    def write(self, row: dict) -> None:
        line = json.dumps({k: _clean(v) if not isinstance(v, str) else v
                           for k, v in row.items()}) + "\n"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "ab", buffering=0) as f:
            size = f.tell()
            try:
                f.write(line.encode())
            except OSError:
                f.truncate(size)
                raise

    @property
    def archived(self) -> pathlib.Path:
        """The gzipped form of the rows, read where `path` itself is absent."""
        return self.path.with_name(self.path.name + ".gz")

    def exists(self) -> bool:
        """Whether there are rows to read (`path` or its gzipped form)."""
        return self.path.exists() or self.archived.exists()

    def read(self) -> list[dict]:
        if self.path.exists():
            text = self.path.read_text()
        elif self.archived.exists():
            text = gzip.decompress(self.archived.read_bytes()).decode()
        else:
            return []
        lines = [line for line in text.splitlines() if line]
        rows = [json.loads(line) for line in lines[:-1]]
        try:
            rows += [json.loads(line) for line in lines[-1:]]
        except json.JSONDecodeError:  # the last write was cut short
            pass
        return rows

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


def steps_to(rows: list[dict], threshold: float, key: str = "env_steps") -> float | None:
    """`key` of the first row whose success is the policy's own and >= threshold, or None."""
    for r in rows:
        if acted_alone(r) and r["success"] >= threshold:
            return r[key]
    return None


# Student's t, two-sided 95 %, by degrees of freedom (1–30); beyond 30 the normal 1.96.
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def mean_ci95(values: list[float]) -> tuple[float, float | None]:
    """The mean of `values` and the half-width of its 95 % t-interval (None for one value)."""
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return float(x.mean()), None
    t = _T95[x.size - 2] if x.size - 1 <= len(_T95) else 1.96
    return float(x.mean()), float(t * x.std(ddof=1) / np.sqrt(x.size))


def value_text(value: float | str) -> str:
    """A swept value as text: a number in its shortest form (0.1, 1e-05), a name as it is."""
    return f"{value:g}" if isinstance(value, (int, float)) else str(value)


def setting_label(values: dict[str, float | str], sep: str = ", ") -> str:
    """A sweep setting's name from its swept values: {"reward.sigma": 0.1} -> "sigma=0.1"."""
    return sep.join(f"{key.split('.', 1)[1]}={value_text(value)}"
                    for key, value in values.items())
