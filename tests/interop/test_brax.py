"""The tasks as brax environments: the per-instance env for brax's wrappers and the batched one
(the project's autoreset) for `wrap_env=False`, with the episode bookkeeping brax's trainers
read, and brax's PPO training on it."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

brax_envs = pytest.importorskip("brax.envs")

from sage_jax.interop import brax as sage_brax  # noqa: E402

STEPS = 3  # a short episode, so an autoreset happens within a few steps


@pytest.fixture(scope="module")
def batched():
    env = sage_brax.BatchedTaskEnv.make("drawer", episode_steps=STEPS)
    return env, jax.jit(env.reset), jax.jit(env.step)


def test_device_put_replicated_is_back_and_stacks_per_device():
    x = {"a": jnp.arange(3.0)}
    out = jax.device_put_replicated(x, jax.local_devices())
    assert out["a"].shape == (len(jax.local_devices()), 3)
    np.testing.assert_array_equal(out["a"].addressable_shards[0].data[0], x["a"])


def test_sizes_are_the_state_and_the_hand_action():
    env = sage_brax.TaskEnv.make("drawer")
    assert (env.observation_size, env.action_size, env.episode_length) == (25, 7, 100)
    assert isinstance(env, brax_envs.Env) and env.backend == "mjx"
    camera = sage_brax.TaskEnv.make("drawer", camera=True, camera_width=8, camera_height=8)
    assert camera.observation_size == {"state": 25, "pixels/depth": (8, 8, 1),
                                       "pixels/seg": (8, 8, 1)}


def test_batched_episodes_restart_with_a_fresh_object_and_brax_bookkeeping(batched):
    env, reset, step = batched
    n = 2  # the batch the other checks compile for
    state = reset(jax.random.split(jax.random.PRNGKey(0), n))
    first_width = state.pipeline_state.info.p_s.joint_range
    action = jnp.zeros((n, 7))
    rewards, dones = [], []
    for _ in range(STEPS + 1):
        state = step(state, action)
        rewards.append(np.asarray(state.reward))
        dones.append(np.asarray(state.done))
    # steps 1..STEPS, done and truncated at STEPS, then a new episode's first step
    np.testing.assert_array_equal(np.stack(dones)[:, 0], [0, 0, 1, 0])
    np.testing.assert_array_equal(state.info["steps"], np.ones(n))
    np.testing.assert_array_equal(state.info["episode_done"], np.zeros(n))
    assert float(state.pipeline_state.info.step[0]) == 1
    # the sums restart after the episode's last step: only the new episode's first reward
    np.testing.assert_allclose(state.info["episode_metrics"]["sum_reward"], rewards[-1],
                               rtol=1e-6)
    np.testing.assert_array_equal(state.info["episode_metrics"]["length"], np.ones(n))
    # the project's autoreset drew new objects (brax's AutoResetWrapper would restore the first)
    assert not np.allclose(state.pipeline_state.info.p_s.joint_range, first_width)
    assert state.obs.shape == (n, 25)


def test_truncation_and_final_success_are_set_on_the_last_step(batched):
    env, reset, step = batched
    state = reset(jax.random.split(jax.random.PRNGKey(1), 2))
    for t in range(STEPS):
        state = step(state, jnp.zeros((2, 7)))
        last = t == STEPS - 1
        np.testing.assert_array_equal(state.info["truncation"], [float(last)] * 2)
        np.testing.assert_array_equal(state.metrics["final_success"],
                                      state.metrics["episode_success"] * last)
    np.testing.assert_array_equal(state.info["episode_metrics"]["length"], [STEPS] * 2)


def test_the_per_instance_env_leaves_the_time_limit_to_brax():
    env = sage_brax.TaskEnv.make("drawer", episode_steps=STEPS)
    wrapped = brax_envs.training.wrap(env, episode_length=STEPS)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
    step = jax.jit(wrapped.step)
    for _ in range(STEPS):
        state = step(state, jnp.zeros((2, 7)))
    # EpisodeWrapper's time limit: done with truncation (bootstrapped), not a termination
    np.testing.assert_array_equal(state.done, [1.0, 1.0])
    np.testing.assert_array_equal(state.info["truncation"], [1.0, 1.0])


def _ppo(env, progress):
    from brax.training.agents.ppo import train as ppo

    return ppo.train(env, wrap_env=False, num_timesteps=256, episode_length=env.episode_length,
                     num_envs=8, batch_size=8, num_minibatches=2, unroll_length=8,
                     num_updates_per_batch=1, num_evals=2, num_eval_envs=8,
                     normalize_observations=True, progress_fn=progress, seed=0)


def _sac(env, progress):
    from brax.training.agents.sac import train as sac

    return sac.train(env, wrap_env_fn=sage_brax.keep_batched, num_timesteps=256,
                     episode_length=env.episode_length, num_envs=8, batch_size=16,
                     min_replay_size=64, max_replay_size=512, grad_updates_per_step=1,
                     num_evals=2, num_eval_envs=8, normalize_observations=True,
                     progress_fn=progress, seed=0)


@pytest.mark.heavy
@pytest.mark.parametrize("train", [_ppo, _sac], ids=["ppo", "sac"])
def test_brax_trainers_run_on_the_batched_env_and_report_its_metrics(train):
    env = sage_brax.BatchedTaskEnv.make("drawer", episode_steps=8)
    seen = []
    _, params, metrics = train(env, lambda step, m: seen.append((step, m)))
    assert seen[0][0] == 0 and seen[-1][0] >= 256
    assert 0.0 <= metrics["eval/episode_final_success"] <= 1.0
    assert metrics["eval/avg_episode_length"] == pytest.approx(8.0)
    assert np.isfinite(metrics["eval/episode_reward"])


def test_the_batched_step_is_the_envs_own_step(batched):
    env, reset, step = batched
    state = reset(jax.random.split(jax.random.PRNGKey(3), 2))
    action = jnp.full((2, 7), 0.3)
    ours = jax.jit(jax.vmap(env.env.step))(state.pipeline_state, action)
    out = step(state, action)
    for a, b in zip(jax.tree.leaves(out.pipeline_state), jax.tree.leaves(ours), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(out.reward, ours.reward)
    np.testing.assert_array_equal(out.obs, sage_brax.state_features(ours.obs))


def test_the_core_never_imports_brax():
    import subprocess
    import sys

    code = ("import sys, sage_jax.tasks, sage_jax.algos.loop, sage_jax.algos.trainers, train; "
            "sys.exit('brax' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], cwd=pathlib.Path(__file__).parents[2]
                          ).returncode == 0
