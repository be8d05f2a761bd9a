"""The offline study's table (experiments/offline_study.sh): per sweep run directory (a task,
a dataset and an offline algorithm; its first setting the baseline — BC, λ_kcs = 0, or
CQL-sparse, α = 1 — and its second the SAGE variant), the final success of each arm (the mean
of its last 3 iterations' closed-loop success; mean ± 95 % interval over seeds) and the
paired difference SAGE − baseline by seed.

    python -m experiments.offline_table RUN_DIR...
"""

from __future__ import annotations

import argparse
import json
import pathlib

from sage_jax.algos import config
from sage_jax.algos.population import interval_text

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
    print(table(parser.parse_args().run_dirs))


if __name__ == "__main__":
    main()
