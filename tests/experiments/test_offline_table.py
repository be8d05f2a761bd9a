"""The offline table's pairing of two sweeps' SAGE arms by seed."""

import json

import numpy as np
import pytest

from experiments import offline_table


def _sweep(path, finals):
    """A sweep.json of two settings (λ_k 0 and 0.5) whose SAGE members end at `finals`."""
    settings = [{"values": {"sage.lambda_kcs": v}} for v in (0.0, 0.5)]
    members = [{"seed": s, "values": {"sage.lambda_kcs": 0.0}, "final_success": 0.1}
               for s in range(len(finals))]
    members += [{"seed": s, "values": {"sage.lambda_kcs": 0.5}, "final_success": f}
                for s, f in enumerate(finals)]
    path.mkdir()
    (path / "sweep.json").write_text(json.dumps({"settings": settings, "members": members}))
    return path


def test_arm_difference_pairs_the_sage_arms_by_seed(tmp_path):
    a = _sweep(tmp_path / "a", [0.5, 0.7, 0.9])
    b = _sweep(tmp_path / "b", [0.4, 0.7, 0.6, 0.2])  # seed 3 has no partner
    d = offline_table.arm_difference(a, b)
    assert d["pairs"] == 3 and d["mean"] == pytest.approx(np.mean([0.1, 0.0, 0.3]))
    with pytest.raises(ValueError, match="share no seed"):
        offline_table.arm_difference(a, _sweep(tmp_path / "c", []))
