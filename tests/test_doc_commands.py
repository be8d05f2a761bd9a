"""Every `python train.py ...` command in README and docs/ parses into a TrainConfig (a doc
example with a typo or a batch that does not split fails here, not in a reader's hands)."""

import pathlib
import re
import shlex

import pytest

from sage_jax.algos import config

ROOT = pathlib.Path(__file__).parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _commands() -> list[tuple[str, list[str]]]:
    """(file name, overrides) of every indented `python train.py` line (continuations joined)."""
    out = []
    for path in DOCS:
        text = re.sub(r"\\\n\s*", " ", path.read_text())
        for line in text.splitlines():
            line = line.split("#")[0].strip()
            if line.startswith("python train.py"):
                args = shlex.split(line)[2:]
                out.append((path.name, [a for a in args if a != "-m"]))
    return out


COMMANDS = _commands()


def test_the_docs_have_train_commands():
    assert len(COMMANDS) >= 10


@pytest.mark.parametrize("name,overrides", COMMANDS, ids=[" ".join(o)[:60] for _, o in COMMANDS])
def test_a_documented_command_parses(name, overrides, tmp_path):
    overrides = [o for o in overrides if not o.startswith(("resume=", "warmup_from="))]
    if any("," in o and "[" not in o for o in overrides):  # a multirun: its first point
        overrides = [o.split(",")[0] if "[" not in o else o for o in overrides]
    config.from_overrides(overrides)
