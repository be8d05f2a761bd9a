"""A short fuzz per input kind (fixed seed): every mutated URDF, OBJ, semantics.txt, MCAP log,
checkpoint and Hydra value either loads or raises the project's own error; none crashes or
hangs. `benchmarks/fuzz.py` runs the full counts."""

import pytest

from benchmarks import fuzz


@pytest.mark.parametrize("kind", list(fuzz.KINDS))
def test_mutated_inputs_load_or_fail_cleanly(kind):
    [row] = fuzz.run([kind], cases=12, seed=1, timeout=60).values()
    assert row["crashes"] == 0, row["crash_messages"]
    assert row["hangs"] == 0
    assert row["cases"] == row["loaded"] + row["clean_errors"] == 12
    assert row["clean_errors"] > 0  # the mutations do reach the loaders' checks
