"""Preemption: a first SIGTERM / SIGINT stops a run after its iteration with a checkpoint and
exit status 0, a second exits at once; the run resumes from that checkpoint."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from sage_jax.algos.loop import Preemption
from sage_jax.io import checkpoint

ROOT = pathlib.Path(__file__).parents[2]


def _python(script: str) -> subprocess.CompletedProcess:
    """`script` run by a fresh interpreter in the repository (its own signal handlers)."""
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)


def test_the_handlers_are_installed_only_inside_and_restored():
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with Preemption() as preemption:
        assert signal.getsignal(signal.SIGTERM) == preemption._handle
        assert signal.getsignal(signal.SIGINT) == preemption._handle
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


def test_a_first_signal_is_held_and_a_second_exits_at_once():
    script = ("import os, signal, time\n"
              "from sage_jax.algos.loop import Preemption\n"
              "with Preemption() as p:\n"
              "    os.kill(os.getpid(), signal.SIGTERM)\n"
              "    time.sleep(0.2)\n"
              "    print('held', p.signal == signal.SIGTERM, flush=True)\n"
              "    os.kill(os.getpid(), signal.SIGINT)\n"
              "    time.sleep(30)\n"
              "    print('not reached')\n")
    done = _python(script)
    assert done.stdout.splitlines() == ["held True"]
    assert done.returncode == 128 + signal.SIGINT
    assert "SIGTERM: stopping after this iteration" in done.stderr


def test_installed_handlers_hold_a_signal_to_the_process_end():
    # train.py installs them for its whole life: a signal after training, while the run
    # writes its summary, lets it finish with status 0 (restored handlers would kill it: -15)
    script = ("import os, signal, time\n"
              "from sage_jax.algos.loop import Preemption\n"
              "with Preemption():\n"
              "    pass\n"
              "p = Preemption().install()\n"
              "os.kill(os.getpid(), signal.SIGTERM)\n"
              "time.sleep(0.2)\n"
              "print('finished', p.signal == signal.SIGTERM, flush=True)\n")
    done = _python(script)
    assert (done.returncode, done.stdout.splitlines()) == (0, ["finished True"])


@pytest.mark.heavy
def test_sigterm_stops_a_run_with_a_checkpoint_and_it_resumes(tmp_path):
    run_dir = tmp_path / "run"
    cache = os.environ.get("SAGE_JAX_CACHE", str(ROOT / ".jax_cache"))
    keys = ["task=drawer", "algo=ppo", "warmup=none", "num_envs=8", "env.episode_steps=10",
            "algo.rollout_steps=10", "algo.epochs=1", "algo.minibatches=2",
            "total_steps=800000", "checkpoint_every=0", "rollout_log_every=0",
            f"cache_dir={cache}"]
    train = [sys.executable, "train.py", *keys]
    proc = subprocess.Popen([*train, f"run_dir={run_dir}"], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    metrics = run_dir / "metrics.jsonl"
    deadline = time.monotonic() + 900
    while not (metrics.is_file() and len(metrics.read_text().splitlines()) >= 2):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()[-2000:]
        time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-2000:]
    rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    stopped = len(rows)
    assert f"SIGTERM: stopped after iteration {stopped} with a checkpoint" in out
    assert f"resume={run_dir}" in out
    assert checkpoint.latest(run_dir / "checkpoints") == checkpoint.path_of(
        run_dir / "checkpoints", stopped)
    resumed = subprocess.run([*train, f"resume={run_dir}", f"max_iterations={stopped + 1}"],
                             cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    assert [r["iteration"] for r in rows] == list(range(stopped + 1))
