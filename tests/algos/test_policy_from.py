"""`policy_from=`: a run that starts from another run's newest policy, on its own task."""

import jax
import numpy as np
import pytest

from sage_jax.algos import config, loop, warm_start
from sage_jax.io import checkpoint

TINY = ["num_envs=4", "algo=ppo", "algo.rollout_steps=4", "env.episode_steps=8", "warmup=none",
        "algo.epochs=1", "algo.minibatches=1", "total_steps=32", "checkpoint_every=1",
        "rollout_log_every=0", "policy.hidden=[16]"]


def _leaves(tree) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A finished two-iteration drawer run."""
    run_dir = tmp_path_factory.mktemp("policy_from") / "drawer"
    loop.run(config.from_overrides([*TINY, "task=drawer"]), run_dir, progress=False, plot=False)
    return run_dir


def test_a_run_starts_from_another_runs_newest_policy_on_its_own_task(source, tmp_path):
    _, trained = checkpoint.load(checkpoint.latest(source / "checkpoints"),
                                 warm_start._runner_shape(config.from_overrides(
                                     [*TINY, "task=drawer"])))
    door = [*TINY, "task=door", "seed=7"]
    fresh = loop.start(config.from_overrides(door), tmp_path / "fresh")
    started = loop.start(config.from_overrides([*door, f"policy_from={source}"]),
                         tmp_path / "door")
    assert started.iteration == 0
    for ours, theirs in zip(_leaves(started.runner.params), _leaves(trained.params),
                            strict=True):
        np.testing.assert_array_equal(ours, theirs)
    assert any(not np.array_equal(a, b) for a, b in zip(
        _leaves(trained.params), _leaves(fresh.runner.params), strict=True))
    # Only the policy comes over: the envs are the door's, the optimiser starts afresh.
    for a, b in zip(_leaves(started.runner.env_state), _leaves(fresh.runner.env_state),
                    strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(_leaves(started.runner.opt_state), _leaves(fresh.runner.opt_state),
                    strict=True):
        np.testing.assert_array_equal(a, b)


def test_policy_from_names_what_does_not_fit(source, tmp_path):
    with pytest.raises(config.ConfigError, match=r"policy_from=.*elsewhere: no config.json"):
        loop.start(config.from_overrides([*TINY, f"policy_from={tmp_path / 'elsewhere'}"]),
                   tmp_path / "a")
    with pytest.raises(config.ConfigError, match=r" is \[16, 7\], this run's \[32, 7\]"):
        loop.start(config.from_overrides([*TINY, "policy.hidden=[32]",
                                          f"policy_from={source}"]), tmp_path / "b")
    with pytest.raises(config.ConfigError, match=r"number of sweep members"):
        loop.start(config.from_overrides([*TINY, "sweep.seeds=2", f"policy_from={source}"]),
                   tmp_path / "c")
    with pytest.raises(config.ConfigError, match=r"policy_from .* warmup_from"):
        config.from_overrides([*TINY, f"policy_from={source}", f"warmup_from={source}"])
