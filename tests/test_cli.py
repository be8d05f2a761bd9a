"""The entry points: argument handling, and eval.py on a tiny trained run."""

import pytest

import eval as evaluate
from sage_jax.io import checkpoint, mcap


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


@pytest.mark.heavy
def test_eval_of_a_trained_run_and_clear_errors(tmp_path):
    from sage_jax.algos import config, loop

    cfg = config.from_mapping(dict(
        task="drawer", algo={"name": "grpo", "group_size": 4, "epochs": 1, "minibatches": 2},
        warmup="none", num_envs=8, total_steps=160, env={"episode_steps": 10},
        rollout_log_every=1, rollout_log_envs=2))
    loop.run(cfg, tmp_path / "run", progress=False, plot=False)
    logs = sorted((tmp_path / "run" / "rollouts").iterdir())
    assert [p.name for p in logs] == ["iteration_000001.mcap", "iteration_000002.mcap"]
    assert mcap.read(logs[-1])["p_k"].shape == (9, 2)  # 10-step episodes less one, 2 envs
    summary = evaluate.main([f"run={tmp_path / 'run'}", "episodes=4",
                             f"mcap={tmp_path / 'eval.mcap'}", "mcap_envs=3"])
    assert mcap.read(tmp_path / "eval.mcap")["reward"].shape == (9, 3)
    assert summary["task"] == "drawer" and summary["policy"] == "grpo iteration 2"
    assert summary["episodes"] == 4 and 0.0 <= summary["success"] <= 1.0
    with pytest.raises(SystemExit, match="not a run directory"):
        evaluate.main([f"run={tmp_path / 'nowhere'}"])
    # A checkpoint of another configuration (its env batch of 4, not 8, in every env leaf),
    # whole: with its own checksum.
    step, leaves = checkpoint.read(sorted((tmp_path / "run" / "checkpoints").iterdir())[-1])
    ckpt = checkpoint.save(tmp_path / "other", step,
                           [x[:4] if x.ndim and x.shape[0] == 8 else x for x in leaves])
    with pytest.raises(SystemExit, match="does not match this run's configuration"):
        evaluate.main([f"run={tmp_path / 'run'}", f"checkpoint={ckpt}"])


def test_importing_the_env_prints_nothing():
    """MJX's messages about its optional warp backend stay out of every command's output."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", "import sage_jax.sim.env"], capture_output=True,
                         text=True, check=True, timeout=120)
    assert out.stdout == ""


def test_no_script_prints_mjx_import_failures():
    """Every benchmark and experiment module imports quietly (MJX prints a line for each
    optional warp backend it cannot import when it is imported before `sage_jax.sim`)."""
    import pathlib
    import subprocess
    import sys

    root = pathlib.Path(__file__).resolve().parent.parent
    modules = [f"{p.parent.name}.{p.stem}" for folder in ("benchmarks", "experiments")
               for p in sorted((root / folder).glob("*.py"))]
    code = "import importlib\n" + "".join(f"importlib.import_module({m!r})\n" for m in modules)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=300, cwd=root)
    assert "Failed to import" not in out.stdout + out.stderr


def test_mjx_does_not_log_its_device_line_at_each_model_transfer(caplog):
    """A run prints its devices once (`loop.cli`); MJX's own line, logged at INFO by every
    `put_model`, is filtered out once the env's package is imported."""
    import logging

    import mujoco
    from mujoco import mjx

    import sage_jax.sim  # noqa: F401

    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody>"
                                           "</mujoco>")
    with caplog.at_level(logging.INFO):
        mjx.put_model(model)
        logging.info("Using JAX default device: a line from elsewhere.")
        logging.info("an ordinary line")
    assert [r.getMessage() for r in caplog.records] == ["an ordinary line"]
