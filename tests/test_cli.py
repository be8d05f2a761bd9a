"""The entry points' argument handling (no simulation)."""

import pytest

import eval as evaluate


def test_wilson_interval_hand_values():
    # 8/10, z = 1.96: centre (0.8 + 0.19208)/1.38416 = 0.71674,
    # half 1.96·sqrt(0.016 + 0.009604)/1.38416 = 0.22658 -> [0.4902, 0.9433]
    lo, hi = evaluate.wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)


def test_eval_rejects_unknown_key_policy_and_task():
    with pytest.raises(SystemExit, match="bad argument 'polcy=expert'"):
        evaluate.parse(["polcy=expert"])
    with pytest.raises(SystemExit, match="unknown policy 'ppo'"):
        evaluate.parse(["policy=ppo"])
    with pytest.raises(SystemExit, match="unknown task 'oven'"):
        evaluate.parse(["task=oven"])
