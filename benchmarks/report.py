"""The benchmarks' output: each row printed as one JSON line as it comes, all saved at the end."""

from __future__ import annotations

import json
import pathlib


def emit(rows: list[dict], row: dict) -> None:
    """Append `row` to `rows` and print it as one JSON line."""
    rows.append(row)
    print(json.dumps(row), flush=True)


def save(rows: list[dict] | dict, path: str | None) -> None:
    """Write `rows` to `path` as indented JSON, where a path is given (a `--json` flag)."""
    if path:
        pathlib.Path(path).write_text(json.dumps(rows, indent=1))
