"""The entry points: argument handling, and eval.py on a tiny trained run."""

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


def test_eval_of_a_trained_run_and_clear_errors(tmp_path):
    from sage_jax.algos import loop

    cfg = dict(task="drawer", algo={"name": "grpo", "group_size": 4, "epochs": 1,
                                    "minibatches": 2},
               warmup="none", num_envs=8, total_steps=160, env={"episode_steps": 10})
    loop.run(loop.train_config(cfg), tmp_path / "run", cfg, progress=False, plot=False)
    summary = evaluate.main([f"run={tmp_path / 'run'}", "episodes=4"])
    assert summary["task"] == "drawer" and summary["policy"] == "grpo iteration 2"
    assert summary["episodes"] == 4 and 0.0 <= summary["success"] <= 1.0
    with pytest.raises(SystemExit, match="not a run directory"):
        evaluate.main([f"run={tmp_path / 'nowhere'}"])
    other = dict(cfg, num_envs=4, algo=dict(cfg["algo"], group_size=2))
    loop.run(loop.train_config(other), tmp_path / "other", other, progress=False, plot=False)
    ckpt = sorted((tmp_path / "other" / "checkpoints").iterdir())[-1]
    with pytest.raises(SystemExit, match="does not match this run's configuration"):
        evaluate.main([f"run={tmp_path / 'run'}", f"checkpoint={ckpt}"])
