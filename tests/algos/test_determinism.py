"""`deterministic=true`: XLA's deterministic GPU ops, set before the process starts XLA."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import pytest

import sage_jax
from sage_jax.algos import config, determinism, loop


def test_the_flag_is_set_before_xla_starts_and_the_run_goes_on():
    """In a fresh process: the flag lands in XLA_FLAGS next to what was there, once."""
    script = ("import os, jax.numpy as jnp; from sage_jax.algos import determinism as d; "
              "d.use_deterministic_ops(True); d.use_deterministic_ops(True); "
              "print(os.environ['XLA_FLAGS']); print(float(jnp.arange(4.0).sum()))")
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=1"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, check=True).stdout.split("\n")
    scheduler = f"{sage_jax.CPU_SCHEDULER_FLAG}=false"  # what importing sage_jax adds
    assert out[0] == f"--xla_force_host_platform_device_count=1 {scheduler} {determinism.FLAG}"
    assert out[1] == "6.0"


def test_a_process_whose_xla_started_without_it_is_refused(monkeypatch):
    jnp.zeros(1).block_until_ready()  # XLA started
    monkeypatch.setenv("XLA_FLAGS", "")
    with pytest.raises(ValueError, match=r"deterministic=true: this process started XLA "
                                         r"without deterministic ops"):
        determinism.use_deterministic_ops(True)
    determinism.use_deterministic_ops(False)  # the default asks nothing
    assert os.environ["XLA_FLAGS"] == ""


def test_train_refuses_deterministic_in_a_process_already_running_without(tmp_path,
                                                                          monkeypatch):
    jax.devices()
    monkeypatch.setenv("XLA_FLAGS", "")
    cfg = config.from_overrides(["task=drawer", "num_envs=8", "deterministic=true"])
    with pytest.raises(loop.ConfigError, match=r"deterministic=true"):
        loop.run(cfg, tmp_path / "run", progress=False, plot=False)
    assert not (tmp_path / "run").exists()
