"""Shared test setup: persistent compilation cache, small shapes, one jitted env per task."""

from __future__ import annotations

import functools
import os
import pathlib

import jax
import pytest

CACHE = pathlib.Path(os.environ.get("SAGE_JAX_CACHE", pathlib.Path(__file__).parents[1] /
                                    ".jax_cache"))
# The suite is compile-bound (RESULTS.md, the suite's time): LLVM's -O1 instead of -O2, and
# XLA's classic CPU emitters instead of its fusion emitters, which compile the env's step in
# about half the time (23 -> 13 s) and run it as fast. XLA reads the flags when the backend
# starts, after this.
for flag in ("--xla_backend_optimization_level=1", "--xla_cpu_use_fusion_emitters=false"):
    if flag.split("=")[0] not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {flag}".strip()
jax.config.update("jax_compilation_cache_dir", str(CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


@functools.cache
def jitted_env(name: str, reward: tuple | dict | None = None, **overrides):
    """(env, jit(vmap(reset)), jit(vmap(step))) for a task, built once per session."""
    from sage_jax import tasks

    env = tasks.make(name, reward=dict(reward) if reward else None, **overrides)
    return env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))


@pytest.fixture(scope="session")
def env_fns():
    return jitted_env


def pytest_addoption(parser):
    parser.addoption("--heavy", action="store_true",
                     help="also run the compile-heavy integration checks marked heavy (CI runs "
                          "them after the fast tier: `pytest --heavy -m heavy`)")
    parser.addoption("--runslow", action="store_true",
                     help="also run the full-size learning checks marked slow")


def pytest_collection_modifyitems(config, items):
    """Leave out the tiers not asked for: `heavy` without --heavy, `slow` without --runslow."""
    left_out = {"heavy": not config.getoption("--heavy"),
                "slow": not config.getoption("--runslow")}
    def wanted(item) -> bool:
        return not any(skip and marker in item.keywords for marker, skip in left_out.items())

    kept = [item for item in items if wanted(item)]
    dropped = [item for item in items if not wanted(item)]
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = kept
