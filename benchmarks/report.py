"""The benchmarks' output: each row printed as one JSON line as it comes, all saved at the end."""

from __future__ import annotations

import json
import os
import pathlib


def emit(rows: list[dict], row: dict) -> None:
    """Append `row` to `rows` and print it as one JSON line."""
    rows.append(row)
    print(json.dumps(row), flush=True)


def save(rows: list[dict] | dict, path: str | None) -> None:
    """Write `rows` to `path` as indented JSON, where a path is given (a `--json` flag)."""
    if path:
        pathlib.Path(path).write_text(json.dumps(rows, indent=1))


def cpu_model() -> str:
    """The CPU model (from /proc/cpuinfo), for the figures' machine."""
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return os.uname().machine
