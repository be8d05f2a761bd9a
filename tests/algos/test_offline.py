"""The offline variants: CQL(H)'s penalty against a NumPy reference, its losses' gradients
reaching only their own parameters, r_t recomputed under the run's reward weights, refusals
naming the key or file, and (heavy) SFT and CQL runs on a recorded dataset that checkpoint and
resume to identical metrics."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax import tasks
from sage_jax.algos import loop, offline, rollout, trainer
from sage_jax.algos.config import ConfigError, CQLConfig, from_overrides
from sage_jax.guidance.losses import kcs_loss
from sage_jax.io import dataset
from sage_jax.io.checkpoint import list_checkpoints


def test_cql_penalty_matches_a_numpy_reference():
    rng = np.random.default_rng(0)
    e, k, n = 2, 3, 5
    q_data = rng.normal(size=(e, n))
    q_uniform = rng.normal(size=(e, k, n))
    q_policy = rng.normal(size=(e, 2 * k, n))
    log_prob = rng.normal(size=(2 * k, n))
    log_density = 7 * np.log(0.5)
    weighted = np.concatenate([q_uniform - log_density, q_policy - log_prob[None]], axis=1)
    expected = np.log(np.exp(weighted).sum(axis=1)).mean(axis=-1) - q_data.mean(axis=-1)
    got = offline.cql_penalty(*map(jnp.asarray, (q_data, q_uniform)), log_density,
                              jnp.asarray(q_policy), jnp.asarray(log_prob))
    np.testing.assert_allclose(got, expected, rtol=1e-5)


def test_returns_to_go_restart_at_each_episode_s_last_step():
    reward = np.array([1.0, 0.0, 2.0, 0.5, 1.0, 3.0, 0.0])
    final = np.array([0, 0, 1, 0, 1, 0, 1], bool)
    expected, later = np.zeros(7), 0.0
    for t in reversed(range(7)):
        later = reward[t] + 0.9 * (0.0 if final[t] else later)
        expected[t] = later
    got = offline.returns_to_go(jnp.asarray(reward), jnp.asarray(final), 0.9)
    np.testing.assert_allclose(got, expected, rtol=1e-6)


def test_calibrated_cql_pushes_the_policy_actions_q_no_lower_than_the_reference():
    """Cal-QL: with V^μ above every sampled Q the penalty sees V^μ for the policy actions, so
    its gradient no longer reaches them; the uniform actions' terms are unchanged."""
    cfg = CQLConfig(hidden=(16,), cql_samples=3)
    batch, key = _batch(), jax.random.PRNGKey(1)
    params = _cql_params(key, cfg)
    gap = jax.jit(lambda ref: offline.cql_losses(params, batch, jnp.ones(6), key, cfg, 0.0,
                                                 -7.0, ref)[1]["cql_gap"])
    plain, floored, far_below = gap(None), gap(jnp.full(6, 50.0)), gap(jnp.full(6, -1e3))
    assert float(floored) > float(plain) + 10  # the floor replaced the policy actions' Q
    np.testing.assert_allclose(far_below, plain, rtol=1e-6)  # a floor below every Q: CQL(H)


def _cql_params(key, cfg: CQLConfig, target_shift: float = 0.0) -> dict:
    """CQL's parameters for `_batch`'s 25 state features and 7 actions, the target critic
    offset from the critic by `target_shift`, and unit state statistics."""
    k_actor, k_critic = jax.random.split(key)
    critic = offline.critic_init(k_critic, 25, 7, cfg.hidden)
    return {"actor": offline.actor_init(k_actor, 25, 7, (16,)), "critic": critic,
            "target": jax.tree.map(lambda x: x + target_shift, critic),
            "log_alpha": jnp.zeros(()), "log_cql_multiplier": jnp.zeros(()),
            "obs_norm": {"mean": jnp.zeros(25), "var": jnp.ones(25), "count": jnp.ones(())}}


def _batch(n=6, obs_dim=(14, 11), action_dim=7, seed=0) -> offline.Transitions:
    rng = np.random.default_rng(seed)
    f = lambda *s: jnp.asarray(rng.normal(size=s), jnp.float32)  # noqa: E731
    obs = lambda: {"proprio": f(n, obs_dim[0]), "privileged": f(n, obs_dim[1])}  # noqa: E731
    concept = {"tcp_pos": f(n, 3), "tcp_quat": jnp.tile(jnp.array([1.0, 0, 0, 0]), (n, 1)),
               "q": jnp.linspace(0.0, 0.2, n), "q0": jnp.zeros(n),
               "joint_range": jnp.tile(jnp.array([0.0, 0.3]), (n, 1)),
               "grasp_pos": f(n, 2, 3), "grasp_quat": jnp.tile(jnp.array([1.0, 0, 0, 0]),
                                                              (n, 2, 1))}
    final = jnp.arange(n) == n - 1
    return offline.Transitions(
        obs=obs(), next_obs=obs(), action=jnp.clip(f(n, action_dim), -1, 1),
        terminal=jnp.zeros(n, bool), final=final, success=(jnp.arange(n) >= 4) * 1.0,
        episode_success=(jnp.arange(n) >= 4) * 1.0, v_star=f(n, 3),
        kcs_mask=jnp.arange(n) % 2 == 0, reached=jnp.arange(n) >= 5, concept=concept)


def test_cql_losses_reach_only_their_own_parameters():
    """The target critic and the state statistics get no gradient; the actor's comes from its
    SAC loss alone (the critic is held fixed there) and the critic's from TD + CQL."""
    cfg = CQLConfig(hidden=(16,), cql_samples=2, lagrange=True)
    batch = _batch()
    key = jax.random.PRNGKey(0)
    params = _cql_params(key, cfg, target_shift=0.1)
    reward = jnp.ones(6)

    def terms(p):
        return offline.cql_losses(p, batch, reward, key, cfg, 0.5, -7.0)

    @jax.jit  # one program for every gradient (op by op, each would compile on its own)
    def gradients(p):
        critic_part = lambda q: (terms(q)[1]["loss_td"]  # noqa: E731
                                 + 2 * cfg.cql_weight * (terms(q)[1]["cql_gap"] - cfg.target_gap))
        return (jax.grad(lambda q: terms(q)[0])(p),
                jax.grad(lambda q: terms(q)[1]["loss_actor"])(p),
                jax.grad(critic_part)(p), terms(p)[1]["cql_gap"])

    grads, actor_only, critic_only, gap = gradients(params)
    for name in ("target", "obs_norm"):
        assert all(np.all(g == 0) for g in jax.tree.leaves(grads[name])), name
    _assert_trees_close(grads["actor"], actor_only["actor"])
    _assert_trees_close(grads["critic"], critic_only["critic"])
    # The multiplier rises while the gap is above its target.
    gap = float(gap)
    assert np.sign(grads["log_cql_multiplier"]) == -np.sign(gap - cfg.target_gap)


def _assert_trees_close(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        assert np.any(x != 0)
        np.testing.assert_allclose(x, y, rtol=1e-4, atol=1e-6)


def test_recomputed_rewards_follow_the_run_s_reward_weights():
    env = tasks.make("drawer")
    batch = _batch()
    hyper = lambda **w: {f"reward.{k}": jnp.float32(v) for k, v in w.items()}  # noqa: E731
    sparse = offline.rewards(env.with_reward(dataclasses.replace(
        env.reward, config=dataclasses.replace(env.reward.config, mode="sparse"))), batch)
    np.testing.assert_array_equal(sparse, batch.success)
    wide = offline.rewards(trainer.with_reward_weights(env, hyper(sigma=1.0)), batch)
    narrow = offline.rewards(trainer.with_reward_weights(env, hyper(sigma=0.05)), batch)
    assert np.all(np.asarray(narrow) < np.asarray(wide))  # the part is short of the goal
    # r_t = α·I_success + (1 − α)·R_AC (eq. 1) with α = 0: R_AC alone.
    r_ac = offline.rewards(trainer.with_reward_weights(env, hyper(alpha=0.0)), batch)
    terminal = dataclasses.replace(env.reward.config, success="terminal", alpha=1.0)
    paid = offline.rewards(env.with_reward(dataclasses.replace(env.reward, config=terminal)),
                           batch)
    np.testing.assert_array_equal(paid, [0, 0, 0, 0, 0, 1])
    assert np.all(np.asarray(r_ac) > 0) and np.all(np.asarray(r_ac) <= 3)


def test_reached_before_is_the_latched_success_of_the_step_before_within_its_episode():
    episode_success = np.array([[0, 0, 1, 1, 1, 1], [0, 1, 1, 0, 0, 1]], np.float32)
    done = np.array([[0, 0, 0, 0, 0, 1], [0, 0, 1, 0, 0, 1]], np.float32)  # 2nd: 2 episodes
    np.testing.assert_array_equal(offline.reached_before(episode_success, done),
                                  [[0, 0, 0, 1, 1, 1], [0, 0, 1, 0, 0, 0]])
    holding = jnp.array([True, True, False, False])
    reached = jnp.array([False, True, False, True])
    np.testing.assert_array_equal(rollout.kcs_gate(holding, reached, False), holding)
    np.testing.assert_array_equal(rollout.kcs_gate(holding, reached, True),
                                  [True, False, False, False])


@pytest.mark.parametrize("until_goal", [False, True])
def test_sft_s_l_kcs_leaves_out_the_steps_past_the_goal_with_kcs_until_goal(until_goal):
    cfg = from_overrides(["algo=sft", "data=x", f"sage.kcs_until_goal={until_goal}"])
    model = offline.OfflineTrainer(cfg)
    runner = model.init(jax.random.PRNGKey(0))
    batch = _batch().replace(kcs_mask=jnp.ones(6, bool))  # held throughout, the goal at step 5
    _, metrics = model._loss(runner.params, batch, runner.hyper, jax.random.PRNGKey(1))
    dist, _ = model.apply(runner.params, batch.obs)
    per_step = np.asarray(kcs_loss(dist.mean[:, :3], batch.v_star))
    expected = per_step[:5].mean() if until_goal else per_step.mean()
    np.testing.assert_allclose(metrics["loss_kcs"], expected, rtol=1e-5)


def _dataset(path, task="drawer", episode_steps=100, drop=()):
    arrays = {"obs/proprio": (14,), "obs/privileged": (11,), "next_obs/proprio": (14,),
              "next_obs/privileged": (11,), "action": (7,), "done": (), "truncated": (),
              "v_star": (3,), "kcs_mask": (), "metric/success": (),
              "metric/episode_success": (), "concept/tcp_pos": (3,), "concept/tcp_quat": (4,),
              "concept/q": (), "concept/q0": (), "concept/joint_range": (2,),
              "concept/grasp_pos": (2, 3), "concept/grasp_quat": (2, 4)}
    shard = {k: np.zeros((1, 2, *s), np.float32) for k, s in arrays.items() if k not in drop}
    env = json.loads(json.dumps(dataclasses.asdict(tasks.make(task).config)))
    return dataset.write(path, [shard], {"task": task,
                                         "env": {**env, "episode_steps": episode_steps}})


def test_offline_configs_refuse_what_they_cannot_use_by_name(tmp_path):
    with pytest.raises(ConfigError, match="algo=cql learns from a recorded dataset: give data="):
        from_overrides(["algo=cql"])
    with pytest.raises(ConfigError, match="algo=ppo collects its own"):
        from_overrides(["algo=ppo", "data=[x]"])
    with pytest.raises(ConfigError, match="policy.kind=vla is for the online algorithms"):
        from_overrides(["algo=sft", "data=x", "policy.kind=vla"])
    with pytest.raises(ConfigError, match="shaping=potential needs Φ"):
        from_overrides(["algo=cql", "data=x", "sage.reward.shaping=potential"])
    with pytest.raises(ConfigError, match="algo=cql has no clip_eps to sweep"):
        from_overrides(["algo=cql", "data=x", "sweep.algo.clip_eps=[0.1,0.2]"])
    sweep = from_overrides(["algo=cql", "data=x", "sweep.reward.sigma=[1,0.1]"])
    assert sweep.sweep.size == 2 and sweep.data == ("x",)


@pytest.mark.parametrize("problem,message", [
    ("task", "recorded on task 'door', this run trains 'drawer'"),
    ("env", r"env.episode_steps=50 \(this run: 100\)"),
    ("arrays", r"lacks the arrays \['concept/q0'\]")])
def test_a_dataset_that_does_not_fit_the_run_is_refused_naming_it(tmp_path, problem, message):
    path = _dataset(tmp_path / "d", task="door" if problem == "task" else "drawer",
                    episode_steps=50 if problem == "env" else 100,
                    drop=("concept/q0",) if problem == "arrays" else ())
    env = json.loads(json.dumps(dataclasses.asdict(tasks.make("drawer").config)))
    with pytest.raises(dataset.DatasetError, match=message):
        offline.load((str(path),), "drawer", env)
    if problem == "task":
        loaded = offline.load((str(_dataset(tmp_path / "e")),) * 2, "drawer", env)
        assert loaded.action.shape == (4, 7) and loaded.concept["grasp_pos"].shape == (4, 2, 3)


def test_a_setting_a_dataset_predates_counts_as_its_default(tmp_path):
    """A dataset whose metadata lacks `env.gripper` (recorded before the setting) was recorded
    with the binary gripper: it loads there and is refused, by name, under `position`."""
    path = _dataset(tmp_path / "d")
    meta = json.loads((path / "meta.json").read_text())
    del meta["env"]["gripper"]
    (path / "meta.json").write_text(json.dumps(meta))
    env = json.loads(json.dumps(dataclasses.asdict(tasks.make("drawer").config)))
    assert offline.load((str(path),), "drawer", env).action.shape == (2, 7)
    refused = r"env.gripper='binary' \(this run: 'position'\)"
    with pytest.raises(dataset.DatasetError, match=refused):
        offline.load((str(path),), "drawer", {**env, "gripper": "position"})


@pytest.mark.heavy
@pytest.mark.parametrize("algo", ["sft", "cql"])
def test_an_offline_run_checkpoints_and_resumes_identically(tmp_path, algo):
    """Four noisy expert episodes of a 12-step drawer recorded; two iterations of 4 updates
    and a 4-env evaluation, whole and cut after the first then resumed: the same rows."""
    from sage_jax.algos import demos
    from sage_jax.data import record

    env = tasks.make("drawer", episode_steps=12)
    policy = record.noisy(demos.expert_policy(demos.ScriptedExpert(env)), 0.2)
    data = record.record(env, policy, None, tmp_path / "data", episodes=4, num_envs=4, seed=0,
                         meta={"policy": "expert", "noise": 0.2})
    keys = [f"algo={algo}", f"data={data}", "env.episode_steps=12", "num_envs=4",
            "algo.updates=8", "algo.updates_per_iteration=4", "algo.batch_size=8",
            "rollout_log_every=0", "checkpoint_every=1"]
    keys += ["algo.hidden=[16]", "algo.cql_samples=2"] if algo == "cql" else []
    whole = loop.run(from_overrides([*keys, f"run_dir={tmp_path / 'whole'}"]), progress=False,
                     plot=False)
    assert [r["iteration"] for r in whole] == [0, 1] and whole[1]["env_steps"] == 2 * 4 * 8
    assert whole[0]["episodes"] == 4 and 0 <= whole[1]["success"] <= 1
    assert ("cql_gap" if algo == "cql" else "loss_bc") in whole[0]
    cut = tmp_path / "cut"
    loop.run(from_overrides([*keys, f"run_dir={cut}", "max_iterations=1"]), progress=False)
    assert len(list_checkpoints(cut / "checkpoints")) == 1
    resumed = loop.run(from_overrides([*keys, f"resume={cut}"]), progress=False, plot=False)
    for a, b in zip(whole, resumed, strict=True):
        for k in a:
            if k != "steps_per_s" and a[k] is not None:
                assert a[k] == pytest.approx(b[k], rel=1e-5, abs=1e-6), k
    _, params, step = loop.load_trained(tmp_path / "whole")
    assert step == 2 and ("actor" in params) == (algo == "cql")


@pytest.mark.parametrize("algo", ["sft", "cql"])
def test_the_algo_yaml_holds_the_config_s_defaults(algo):
    import pathlib

    import yaml

    from sage_jax.algos.config import ALGOS

    path = pathlib.Path(__file__).parents[2] / f"sage_jax/configs/algo/{algo}.yaml"
    defaults = json.loads(json.dumps(dataclasses.asdict(ALGOS[algo]())))
    assert yaml.safe_load(path.read_text()) == {"name": algo, **defaults}
