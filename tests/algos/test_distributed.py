"""Data-parallel training on 4 forced CPU devices (in a subprocess: the device count is fixed
when JAX starts): a PPO iteration, and GRPO's warm-up and first RL iteration, equal the
single-device ones; envs are split along `data`, parameters replicated; resume works across
device counts; bad batches are refused."""

import json
import os
import pathlib
import subprocess
import sys

import pytest

pytestmark = pytest.mark.heavy


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    # Compile-bound (tiny batches, a dozen functions): the CPU backend's LLVM optimisation
    # off cuts its compile time by a sixth; 1 and 4 devices are compiled alike. Not for the
    # whole suite: at level 0 the class fit's gradient (expert/fit.py) comes out NaN under
    # jit, finite at the default level and op by op (jax 0.10.2).
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4 "
                                      "--xla_backend_optimization_level=0"}
    root = pathlib.Path(__file__).parents[2]
    cache = os.environ.get("SAGE_JAX_CACHE", str(root / ".jax_cache"))
    script = pathlib.Path(__file__).with_name("distributed_check.py")
    done = subprocess.run([sys.executable, str(script), str(tmp_path_factory.mktemp("dist")),
                           cache], env=env, capture_output=True, text=True, timeout=1500,
                          cwd=root)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("algo", ["ppo", "grpo"])
def test_four_devices_equal_one(report, algo):
    assert report["devices"] == 4
    assert report[algo]["params"] < 1e-4
    assert report[algo]["metrics"] < 1e-4


@pytest.mark.parametrize("algo", ["ppo", "grpo"])
def test_envs_split_along_data_and_parameters_replicated(report, algo):
    assert report[algo]["envs_along_data"]  # 8 envs: 2 on each of the 4 devices
    assert report[algo]["params_replicated"]


def test_a_population_splits_its_members_over_the_devices(report):
    assert report["population"]["members_along_data"]  # 4 members: one on each device
    assert report["population"]["params"] < 1e-4
    assert report["population"]["metrics"] < 1e-4


def test_resume_on_another_device_count(report):
    assert report["cut"] == [0, 1, 2]
    assert report["resume"]["iterations"] == [0, 1, 2, 3]
    assert report["resume"]["max_rel_diff"] < 1e-4


def test_bad_batches_are_refused(report):
    assert "multiple of the device count (4)" in report["indivisible"]
    assert "no group straddles two devices" in report["straddling"]
