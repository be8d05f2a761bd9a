"""PPO/GRPO losses on hand-made batches, GRPO groups, and tiny end-to-end runs that write
metrics and checkpoints and resume to identical metrics."""

import dataclasses
import json
import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from sage_jax.algos import config, grpo, loop, ppo, warm_start
from sage_jax.algos.config import (
    GRPOConfig,
    PPOConfig,
    RunConfig,
    SageConfig,
    SFTConfig,
    TrainConfig,
)
from sage_jax.algos.trainer import Trainer, mean_by_part, minibatch_epochs, rollout_metrics
from sage_jax.io import checkpoint
from sage_jax.nn.distributions import DiagNormal
from sage_jax.sim.env import EnvConfig


def _apply(mean, log_std=0.0, value=0.0):
    def apply(params, obs):
        n = obs["x"].shape[0]
        return (DiagNormal(mean=jnp.broadcast_to(params["m"] * mean, (n, 7)),
                           log_std=jnp.full((n, 7), log_std)), jnp.full((n,), value))
    return apply


def _batch(n=4, adv=None, action=None, log_prob=None, v_star=None, mask=None):
    action = jnp.zeros((n, 7)) if action is None else action
    dist = DiagNormal(mean=jnp.zeros((n, 7)), log_std=jnp.zeros((n, 7)))
    return ppo.Batch(obs={"x": jnp.zeros((n, 1))}, action=action,
                     log_prob=dist.log_prob(action) if log_prob is None else log_prob,
                     advantage=jnp.ones(n) if adv is None else adv, target=jnp.ones(n),
                     value=jnp.zeros(n),
                     v_star=jnp.tile(jnp.array([1.0, 0, 0]), (n, 1)) if v_star is None else v_star,
                     kcs_mask=jnp.ones(n, bool) if mask is None else mask)


def test_ppo_loss_hand_values_at_ratio_one():
    cfg = PPOConfig(normalize_advantages=False, value_coef=0.5, entropy_coef=0.0)
    loss, m = ppo.ppo_loss({"m": jnp.float32(1.0)}, _apply(jnp.zeros(7)), _batch(), cfg)
    # ratio 1 -> surrogate = A = 1 -> policy loss −1; value loss 0.5·(0 − 1)² = 0.5
    assert float(m["policy_loss"]) == pytest.approx(-1.0)
    assert float(m["value_loss"]) == pytest.approx(0.5)
    assert float(loss) == pytest.approx(-1.0 + 0.5 * 0.5)
    assert float(m["approx_kl"]) == pytest.approx(0.0, abs=1e-7)


def test_ppo_clips_the_ratio():
    cfg = PPOConfig(normalize_advantages=False, clip_eps=0.2)
    # Old log-prob lower by 1 -> ratio e ≈ 2.718 > 1.2; positive advantage -> clipped to 1.2
    b = _batch()
    b = b.replace(log_prob=b.log_prob - 1.0)
    _, m = ppo.ppo_loss({"m": jnp.float32(1.0)}, _apply(jnp.zeros(7)), b, cfg)
    assert float(m["policy_loss"]) == pytest.approx(-1.2, abs=1e-5)
    assert float(m["clip_fraction"]) == 1.0


def test_kcs_term_only_where_engaged():
    cfg = PPOConfig(normalize_advantages=False)
    mean = jnp.array([-1.0, 0, 0, 0, 0, 0, 0])  # opposite to v* = +x: L_kcs = 2
    mask = jnp.array([True, False, False, False])
    _, m = ppo.ppo_loss({"m": jnp.float32(1.0)}, _apply(mean), _batch(mask=mask), cfg, 0.5)
    assert float(m["loss_kcs"]) == pytest.approx(2.0)
    _, m0 = ppo.ppo_loss({"m": jnp.float32(1.0)}, _apply(mean),
                         _batch(mask=jnp.zeros(4, bool)), cfg, 0.5)
    assert float(m0["loss_kcs"]) == 0.0


def test_target_kl_stops_an_iterations_steps_at_the_first_minibatch_past_it():
    # loss −w climbs w by 1 a step (SGD, lr 1); the "KL" reported is w before the step
    loss = lambda p, _: (-p["w"], {"approx_kl": p["w"]})
    run = lambda target: minibatch_epochs(loss, optax.sgd(1.0), {"w": jnp.array(0.0)},
                                          optax.sgd(1.0).init({"w": 0.0}), jnp.zeros((6, 1)),
                                          jax.random.PRNGKey(0), 2, 3, target)
    params, _, metrics = run(None)
    assert float(params["w"]) == 6.0 and "update_fraction" not in metrics
    params, _, metrics = jax.jit(run)(2.5)  # w = 0, 1, 2 are taken; w = 3 > 2.5 stops the rest
    assert float(params["w"]) == 3.0
    assert float(metrics["update_fraction"]) == pytest.approx(3 / 6)
    params, _, metrics = jax.jit(run)(jnp.inf)  # a swept member without a limit
    assert float(params["w"]) == 6.0 and float(metrics["update_fraction"]) == 1.0


def test_target_kl_sweeps_with_inf_for_no_limit():
    cfg = config.from_overrides(["algo=ppo", "sweep.algo.target_kl=[inf,0.02]"])
    assert cfg.sweep.values == (("algo.target_kl", (float("inf"), 0.02)),)
    assert config.hyper_of(cfg)["algo.target_kl"] == float("inf")  # null: no limit
    assert config.hyper_of(config.with_values(cfg, {"algo.target_kl": 0.02})
                           )["algo.target_kl"] == 0.02


def test_grpo_advantages_standardised_within_groups():
    returns = jnp.array([1.0, 3.0, 10.0, 10.0, 0.0, 4.0])
    adv = grpo.group_advantages(returns, 2)
    # group (1, 3): mean 2, std 1 -> (−1, 1); (10, 10): 0; (0, 4): (−1, 1)
    np.testing.assert_allclose(adv, [-1, 1, 0, 0, -1, 1], atol=1e-5)
    np.testing.assert_allclose(adv.reshape(-1, 2).sum(1), 0, atol=1e-6)


def test_grpo_loss_hand_value_and_reference_kl():
    cfg = GRPOConfig(kl_beta=0.1)
    adv = jnp.array([1.0, -1.0, 2.0, 0.0])
    loss, m = grpo.grpo_loss({"m": jnp.float32(1.0)}, _apply(jnp.ones(7)), _batch(adv=adv),
                             cfg, ref_params={"m": jnp.float32(0.0)})
    # the policy mean moved from 0 to 1 on every dim: KL to the reference = 7 · 0.5 = 3.5
    assert float(m["kl_ref"]) == pytest.approx(3.5, abs=1e-5)
    assert np.isfinite(float(loss))


def test_group_keys_require_whole_groups():
    keys = grpo.group_keys(jax.random.PRNGKey(0), 8, 4)
    np.testing.assert_array_equal(keys[0], keys[3])
    assert not np.array_equal(keys[3], keys[4])
    with pytest.raises(ValueError, match="multiple of grpo group_size"):
        grpo.group_keys(jax.random.PRNGKey(0), 6, 4)


TINY = dict(num_envs=8, env=EnvConfig(episode_steps=10), warmup="none")


@pytest.mark.heavy
def test_grpo_groups_share_their_initial_state():
    """Also: `min_std` above the initial std (exp(-0.5)) sets the RL policy's std, and with
    `obs_norm_in_rl` off an RL iteration leaves the observation normaliser as it was."""
    trainer = Trainer(TrainConfig(total_steps=160, algo=GRPOConfig(
        group_size=4, epochs=1, minibatches=2, min_std=0.7, obs_norm_in_rl=False), **TINY))
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    qpos = np.asarray(runner.env_state.data.qpos)
    width = np.asarray(runner.env_state.info.params["carcass"]["width"])
    np.testing.assert_array_equal(qpos[0], qpos[3])
    np.testing.assert_array_equal(width[:4], width[0])
    assert width[0] != width[4]
    before = runner.params["obs_norm"]
    runner, metrics = jax.jit(trainer.iteration)(runner)
    jax.tree.map(np.testing.assert_array_equal, runner.params["obs_norm"], before)
    assert int(metrics["episodes"]) == 8  # one fixed-horizon episode per env
    assert np.isfinite(float(metrics["loss"]))
    action_dim = trainer.env.action_size
    assert float(metrics["entropy"]) == pytest.approx(
        action_dim * (np.log(0.7) + 0.5 * (1 + np.log(2 * np.pi))), rel=1e-5)


@pytest.mark.parametrize("advantage,group_means_zero", [("split", False), ("split_group", True)])
def test_grpo_split_advantage_centres_the_dense_part_where_the_config_says(advantage,
                                                                           group_means_zero):
    trainer = Trainer(TrainConfig(total_steps=160, algo=GRPOConfig(group_size=4,
                                                                   advantage=advantage), **TINY))
    # [T=2, B=8]: two groups of 4 whose dense returns differ by 3, no success
    dense = jnp.tile(jnp.array([0.1, 0.2, 0.3, 0.4, 3.1, 3.2, 3.3, 3.4]) / 2, (2, 1))
    traj = types.SimpleNamespace(reward=dense, metrics={"reward_success": jnp.zeros((2, 8)),
                                                        "reward_dense": dense})
    adv, target = trainer._advantages(traj, None)
    assert adv.shape == (2, 8) and not np.any(np.asarray(target))
    group_means = np.asarray(adv[0]).reshape(2, 4).mean(axis=1)
    assert np.allclose(group_means, 0.0, atol=1e-6) == group_means_zero


@pytest.mark.parametrize("balance", [False, True])
def test_grpo_balances_the_parts_advantages_only_where_the_config_says(balance):
    algo = GRPOConfig(group_size=4, advantage="split_group", balance_parts=balance)
    trainer = Trainer(TrainConfig(total_steps=160, algo=algo,
                                  **{**TINY, "task": "storage_furniture"}))
    # [T=2, B=8]: a group of the upper drawer with one success, one of the door without
    success = jnp.zeros((2, 8)).at[1, 0].set(1.0)
    dense = jnp.tile(jnp.array([0.0, 0.0, 0.0, 0.0, 0.2, -0.2, 0.1, -0.1]), (2, 1))
    instruction = jnp.tile(jnp.array([0, 0, 0, 0, 2, 2, 2, 2]), (2, 1))
    traj = types.SimpleNamespace(reward=success + dense, obs={"instruction": instruction},
                                 metrics={"reward_success": success, "reward_dense": dense})
    adv = np.asarray(trainer._advantages(traj, None)[0][0])
    door_rms, drawer_rms = np.sqrt(np.mean(adv[4:] ** 2)), np.sqrt(np.mean(adv[:4] ** 2))
    assert (door_rms == pytest.approx(drawer_rms, rel=1e-4)) == balance
    assert np.all(np.argsort(adv[4:]) == [1, 3, 2, 0])


# The fast tier keeps the warm-up's run (the default command's path); PPO's run, checkpoints
# and resume are also in the population test's single run.
@pytest.mark.parametrize("algo,warmup", [pytest.param("ppo", "none", marks=pytest.mark.heavy),
                                         ("grpo", "sft")])
def test_tiny_run_writes_metrics_checkpoints_and_resumes_identically(tmp_path, monkeypatch,
                                                                     algo, warmup):
    """PPO alone, and GRPO after the warm-up: iterations 0–1 are SFT (the expert driving half
    the envs alone) and the cut at 3 resumes across the hand-over; there GRPO's KL to the
    reference (the warm-up's policy) is on, and checkpointed."""
    kl_beta = 0.1 if warmup == "sft" else 0.0
    algos = {"ppo": PPOConfig(rollout_steps=10, epochs=1, minibatches=2),
             "grpo": GRPOConfig(group_size=4, epochs=1, minibatches=2, kl_beta=kl_beta)}
    cfg = TrainConfig(algo=algos[algo], total_steps=4 * 8 * 10,
                      sft=SFTConfig(iterations=2, epochs=1, minibatches=2,
                                    expert_envs=0.5 if warmup == "sft" else 0.0),
                      run=RunConfig(checkpoint_every=2, rollout_log_every=0),
                      **{**TINY, "warmup": warmup})
    whole = loop.run(cfg, tmp_path / "whole", progress=False)
    assert len(whole) == 4
    assert len(checkpoint.list_checkpoints(tmp_path / "whole" / "checkpoints")) == 2
    assert (tmp_path / "whole" / "learning_curve.png").is_file()
    assert list((tmp_path / "whole" / "tensorboard").glob("events.out.tfevents.*"))
    for key in ("success", "reward/reward", "reward/phi_afford", "approx_kl", "entropy"):
        assert key in whole[-1]
    assert [r["warmup"] for r in whole] == ([1.0, 1.0, 0.0, 0.0] if warmup == "sft" else [0.0] * 4)
    if warmup == "sft":
        # The warm-up counts the 4 envs of the mixture, not the 4 the expert drives alone.
        assert whole[0]["episodes"] == whole[1]["episodes"] == 4
        # The policy leaves the reference within the first RL iteration.
        assert whole[2]["kl_ref"] > 0 and whole[3]["kl_ref"] > 0
    with_run = lambda **run: dataclasses.replace(  # noqa: E731
        cfg, run=dataclasses.replace(cfg.run, **run))
    loop.run(with_run(max_iterations=3), tmp_path / "cut", progress=False)
    resumed = loop.run(with_run(resume=str(tmp_path / "cut")), progress=False)
    runs = [resumed]
    if warmup == "sft":
        # RL from the whole run's warm-up: its rows copied, then the same RL iterations.
        runs.append(loop.run(with_run(warmup_from=str(tmp_path / "whole")),
                             tmp_path / "shared", progress=False, plot=False))
        assert runs[1][:2] == whole[:2]  # copied, timings too: the warm-up did not run again
        assert checkpoint.list_checkpoints(tmp_path / "shared" / "checkpoints")[0].name == (
            checkpoint.path_of(".", 2).name)
    for rows in runs:
        assert [r["iteration"] for r in rows] == [0, 1, 2, 3]
        for a, b in zip(whole, rows, strict=True):
            for k in a:
                if k != "steps_per_s" and a[k] is not None:
                    assert a[k] == pytest.approx(b[k], rel=1e-5, abs=1e-6), k
    if warmup == "sft":
        # stop_at_success ends the run after the first iteration every member's own success
        # reaches it (forced here from the first RL iteration on), with its checkpoint.
        monkeypatch.setattr(loop, "_all_reached",
                            lambda rows, threshold: threshold == 0.5 and rows[0]["iteration"] >= 2)
        stopped = loop.run(with_run(stop_at_success=0.5), tmp_path / "stopped", progress=False)
        assert [r["iteration"] for r in stopped] == [0, 1, 2]
        assert checkpoint.list_checkpoints(tmp_path / "stopped" / "checkpoints")[-1].name == (
            checkpoint.path_of(".", 3).name)
        assert (tmp_path / "stopped" / "learning_curve.png").is_file()


def test_success_by_part_counts_each_instructions_finished_episodes_only():
    # [T=2, B=4]: env 0 (part 0) succeeds, env 1 (part 0) fails, env 2 (part 1) finishes at
    # t=0 failed, then a part-2 episode starts there and does not finish; env 3 (part 1)
    # succeeds at t=1.
    success = jnp.array([[1, 0, 0, 0], [1, 0, 0, 1.0]])
    done = jnp.array([[False, False, True, False], [True, True, False, True]])
    instruction = jnp.array([[0, 0, 1, 1], [0, 0, 2, 1]])
    parts = mean_by_part("success", success, done, instruction, ("open a", "open b", "open the c"))
    assert float(parts["success/open_a"]) == 0.5
    assert float(parts["success/open_b"]) == 0.5
    assert np.isnan(float(parts["success/open_the_c"]))
    assert mean_by_part("success", success, done, instruction, ("open a",)) == {}


def test_success_of_a_several_part_task_is_the_mean_over_its_parts():
    # [T=1, B=4]: part 0 drew three finished episodes, all successes; part 1 one, a failure.
    # Over episodes that is 0.75; stratified by part it is 0.5, whatever share each part drew.
    metrics = {"episode_success": jnp.array([[1.0, 1.0, 1.0, 0.0]])}
    done = jnp.ones((1, 4), bool)
    instruction = jnp.array([[0, 0, 0, 1]])
    out = rollout_metrics(metrics, done, instruction, ("open a", "open b"))
    assert float(out["success"]) == 0.5
    assert float(out["success/open_a"]) == 1.0 and float(out["success/open_b"]) == 0.0
    # A part with no finished episode is left out of the mean, not counted as 0.
    three = rollout_metrics(metrics, done, instruction, ("a", "b", "c"))
    assert float(three["success"]) == 0.5
    single = rollout_metrics(metrics, done, jnp.zeros((1, 4), jnp.int32), ("a",))
    assert float(single["success"]) == 0.75 and "success/a" not in single


def test_advantage_by_part_averages_each_instructions_trajectories():
    advantage = jnp.array([1.0, 3.0, -2.0, 0.5])
    instruction = jnp.array([0, 0, 1, 1])
    parts = mean_by_part("advantage", advantage, jnp.ones(4), instruction,
                         ("open a", "open b", "open the c"))
    assert float(parts["advantage/open_a"]) == 2.0
    assert float(parts["advantage/open_b"]) == -0.75
    assert np.isnan(float(parts["advantage/open_the_c"]))
    assert mean_by_part("advantage", advantage, jnp.ones(4), instruction, ("open a",)) == {}


def test_all_reached_counts_only_the_policys_own_success_of_every_member():
    rl = lambda success: {"success": success, "sft_beta": 0.0}  # noqa: E731
    assert loop._all_reached([rl(0.8), rl(0.9)], 0.8)
    assert not loop._all_reached([rl(0.8), rl(0.7)], 0.8)
    assert not loop._all_reached([{"success": 1.0, "sft_beta": 0.5}], 0.8)  # the expert drove
    assert not loop._all_reached([rl(1.0)], None)
    with pytest.raises(ValueError, match="stop_at_success"):
        RunConfig(stop_at_success=1.5)


def test_a_shared_warmup_refuses_what_its_warmup_did_not_run(tmp_path):
    """`warmup_from` takes a run whose warm-up read the same config: RL's keys and the
    ablation's arms may differ, any other key is named; a missing checkpoint is named."""
    source = {"task": "drawer", "num_envs": 8, "total_steps": 1000, "sft": {"epochs": 8},
              "sage": {"params": "estimated", "align": True, "reward": "concept"},
              "algo": {"name": "ppo", "learning_rate": 3e-4, "gamma": 0.99}}
    arm = {**source, "total_steps": 5000, "run_dir": "elsewhere",
           "sage": {**source["sage"], "params": "gt_all", "align": False},
           "algo": {**source["algo"], "learning_rate": 3e-5}}
    assert warm_start.warmup_mismatch(source, arm) == []
    bad = {**arm, "num_envs": 16, "sft": {"epochs": 1},
           "sage": {**arm["sage"], "reward": "sparse"},
           "algo": {**arm["algo"], "name": "grpo", "gamma": 0.9}}
    assert warm_start.warmup_mismatch(source, bad) == [
        "algo.gamma", "algo.name", "num_envs", "sage.reward", "sft.epochs"]
    # A key the source's config predates counts as its default there.
    newer = {**arm, "sage": {**arm["sage"], "fit_steps": 0}}
    assert warm_start.warmup_mismatch(source, newer) == []
    assert warm_start.warmup_mismatch(source, {**arm, "sage": {**arm["sage"], "fit_steps": 5}}) == [
        "sage.fit_steps"]
    run_dir = tmp_path / "source"
    with pytest.raises(loop.ConfigError, match=r"warmup_from=.*source: no config.json"):
        warm_start.warmup_of(run_dir, arm, 2, None)
    run_dir.mkdir()
    (run_dir / "config.json").write_text(json.dumps(source))
    with pytest.raises(loop.ConfigError, match=r"other values of \['num_envs'\]"):
        warm_start.warmup_of(run_dir, {**arm, "num_envs": 16}, 2, None)
    with pytest.raises(loop.ConfigError, match=r"no checkpoint of iteration 2 .*kept: none"):
        warm_start.warmup_of(run_dir, arm, 2, None)
    with pytest.raises(loop.ConfigError, match=r"no warm-up to share"):
        warm_start.warmup_of(run_dir, arm, 0, None)


def test_config_errors_name_the_key():
    build = config.from_mapping
    with pytest.raises(config.ConfigError, match=r"algo.learning_rat"):
        build({"algo": {"name": "ppo", "learning_rat": 1.0}})
    with pytest.raises(config.ConfigError, match=r"'sage.kcs' must be true or false"):
        build({"sage": {"kcs": "yes"}})
    with pytest.raises(config.ConfigError, match=r"algo 'sac' unknown"):
        build({"algo": {"name": "sac"}})
    with pytest.raises(config.ConfigError, match=r"'algo'.*min_std must be >= 0"):
        build({"algo": {"name": "grpo", "min_std": -0.1}})
    with pytest.raises(config.ConfigError, match=r"algo.target_kl must be > 0 or null"):
        build({"algo": {"name": "ppo", "target_kl": 0.0}})
    with pytest.raises(config.ConfigError, match=r"'sft'.*expert_envs must be in \[0, 1\)"):
        build({"sft": {"expert_envs": 1.0}})
    with pytest.raises(config.ConfigError, match=r"'sft'.*student_action 'greedy' unknown"):
        build({"sft": {"student_action": "greedy"}})
    with pytest.raises(config.ConfigError, match=r"unknown config key\(s\) \['num_envz'\]"):
        build({"num_envz": 8})
    with pytest.raises(config.ConfigError, match=r"'env.episode_steps' must be int"):
        build({"env": {"episode_steps": "long"}})
    with pytest.raises(config.ConfigError, match=r"'run'.*checkpoint_every must be >= 0"):
        build({"checkpoint_every": -1})
    with pytest.raises(config.ConfigError, match=r"'num_envs' must be int, got inf"):
        build({"num_envs": float("inf")})
    with pytest.raises(config.ConfigError, match=r"'total_steps' must be int, got 0.5"):
        build({"total_steps": 0.5})
    with pytest.raises(config.ConfigError, match=r"algo.advantage 'batch' unknown; allowed: "
                                                 r"group, split, split_group"):
        build({"algo": {"name": "grpo", "advantage": "batch"}})
    with pytest.raises(config.ConfigError, match=r"group_size must be >= 1, got 0"):
        build({"algo": {"name": "grpo", "group_size": 0}})
    with pytest.raises(config.ConfigError, match=r"Could not override 'run.devices'"):
        config.from_overrides(["run.devices=[1,[2]]"])


def test_the_config_round_trips_through_its_mapping():
    """config.json holds what from_mapping reads back; the Hydra defaults are TrainConfig's."""
    cfg = config.from_overrides(["algo=ppo", "num_envs=16", "env.episode_steps=50",
                                 "checkpoint_every=5"])
    assert isinstance(cfg.algo, PPOConfig) and cfg.run.checkpoint_every == 5
    assert cfg.env.episode_steps == 50
    assert config.from_mapping(json.loads(json.dumps(config.to_mapping(cfg)))) == cfg
    assert config.from_overrides([]) == TrainConfig()


def test_cli_rejects_an_unknown_key():
    out = subprocess.run([sys.executable, "train.py", "num_envz=8"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode != 0
    assert "num_envz" in out.stderr


def test_more_devices_than_available_is_a_config_error(tmp_path):
    with pytest.raises(loop.ConfigError, match=r"devices=\d+, but 1 device\(s\) are available"):
        loop.run(TrainConfig(run=RunConfig(devices=jax.device_count() + 1)), tmp_path / "run")
    with pytest.raises(loop.ConfigError, match="'auto' or a positive integer"):
        loop.run(TrainConfig(run=RunConfig(devices="many")), tmp_path / "run")


def test_default_run_dirs_are_unique_within_a_second(tmp_path, monkeypatch):
    import datetime

    class Frozen(datetime.datetime):  # both calls within one second, however slow the machine
        @classmethod
        def now(cls, tz=None):
            return cls(2026, 1, 1, 12, 0, 0)

    monkeypatch.setattr(loop.datetime, "datetime", Frozen)
    cfg = TrainConfig()
    first = loop.default_run_dir(cfg, str(tmp_path))
    first.mkdir(parents=True)
    second = loop.default_run_dir(cfg, str(tmp_path))
    assert second != first and second.name.startswith(first.name)


def test_config_yaml_env_section_matches_env_config_defaults():
    import dataclasses
    import pathlib

    import yaml

    cfg = yaml.safe_load((pathlib.Path(__file__).parents[2] / "sage_jax/configs/config.yaml")
                         .read_text())
    defaults = {f.name: f.default for f in dataclasses.fields(EnvConfig)}
    assert cfg["env"] == defaults


def test_config_yaml_policy_sections_match_their_defaults():
    import dataclasses
    import pathlib

    import yaml

    from sage_jax.expert.tracker import TrackerConfig
    from sage_jax.policy.state_policy import StatePolicyConfig
    from sage_jax.policy.vla import VLAConfig

    cfg = yaml.safe_load((pathlib.Path(__file__).parents[2] / "sage_jax/configs/config.yaml")
                         .read_text())
    assert cfg["vla"] == dataclasses.asdict(VLAConfig())
    assert cfg["tracker"] == dataclasses.asdict(TrackerConfig())
    policy = dataclasses.asdict(StatePolicyConfig())
    policy["hidden"] = list(policy["hidden"])
    assert cfg["policy"] == policy
    assert cfg["sft"] == dataclasses.asdict(SFTConfig())
    top = TrainConfig()
    assert (cfg["task"], cfg["warmup"], cfg["num_envs"], cfg["total_steps"]) == (
        top.task, top.warmup, top.num_envs, top.total_steps)


@pytest.mark.heavy
def test_vla_trains_on_both_cameras_and_its_adapter_against_the_frozen_teacher():
    """The VLA on the front and the wrist camera, with L_align (the random-feature teacher):
    two PPO iterations move both cameras' patch embeddings and the Adapter, with λ_a(t)
    decaying over them."""
    from sage_jax.policy.state_policy import StatePolicyConfig
    from sage_jax.policy.vla import VLAConfig

    cfg = TrainConfig(num_envs=4, total_steps=4 * 5 * 2, warmup="none",
                      env=EnvConfig(episode_steps=10, camera=True, wrist_camera=True,
                                    camera_width=16, camera_height=16),
                      sage=SageConfig(align=True, lambda_align=0.5),
                      policy=StatePolicyConfig(kind="vla"),
                      vla=VLAConfig(dim=16, depth=2, heads=2, patch=8, feature_layer=1),
                      algo=PPOConfig(rollout_steps=5, epochs=1, minibatches=2))
    trainer = Trainer(cfg)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    step = jax.jit(trainer.iteration)
    after, first = step(runner)
    _, second = step(after)
    assert np.isfinite(float(first["loss"]))
    assert 0.0 < float(first["loss_align"]) < 2.0
    # λ_a(t) = λ_a0 · max(0, 1 − t / T_a), T_a = the 2 RL iterations.
    assert float(first["lambda_align"]) == pytest.approx(0.5)
    assert float(second["lambda_align"]) == pytest.approx(0.25)
    moved = jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()), runner.params, after.params)
    assert moved["patches"]["w"] > 0 and moved["wrist_patches"]["w"] > 0
    assert max(jax.tree.leaves(moved["adapter"])) > 0


def test_align_needs_the_vla_with_the_camera():
    with pytest.raises(ValueError, match="policy.kind=vla and env.camera=true"):
        TrainConfig(sage=SageConfig(align=True))
