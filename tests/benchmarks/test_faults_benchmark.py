"""The kill benchmark at small counts: killed runs (at a random moment and inside a checkpoint
write) resume to the uninterrupted run's rows, and a SIGTERM exits 0 with a checkpoint."""

import os
import pathlib

import pytest

from benchmarks import faults

ROOT = pathlib.Path(__file__).parents[2]


@pytest.mark.heavy
def test_killed_runs_resume_identically_and_sigterm_checkpoints(tmp_path):
    cache = os.environ.get("SAGE_JAX_CACHE", str(ROOT / ".jax_cache"))
    result = faults.main(["--kills", "2", "--in-write", "1", "--terms", "1", "--seed", "3",
                          "--out", str(tmp_path / "runs"), "--cache", cache])
    assert (result["kills"], result["resumed"], result["identical"]) == (2, 2, 2)
    assert result["in_write"] >= 1 and result["max_iterations_lost"] <= 1
    assert (result["terms"], result["term_exit_0"], result["term_checkpoint_at_stop"]) == (1, 1, 1)
