"""A sweep as one population: its config (grid, sweepable keys, checks), a 2-member population
that equals the single runs of its members and resumes to identical rows, and its summary."""

import dataclasses
import json
import shutil

import jax
import numpy as np
import pytest

from sage_jax.algos import config, loop, population
from sage_jax.algos.config import ConfigError, SweepConfig
from sage_jax.io import checkpoint, metrics

TINY = ["num_envs=4", "algo=ppo", "algo.rollout_steps=4", "env.episode_steps=8", "warmup=none",
        "algo.epochs=1", "algo.minibatches=1", "total_steps=24", "checkpoint_every=1",
        "rollout_log_every=0", "policy.hidden=[16]"]


def test_the_grid_is_every_combination_times_the_seeds():
    cfg = config.from_overrides(["num_envs=96", "sweep.reward.sigma=[1,0.1]",
                                 "sweep.algo.learning_rate=[3e-4,1e-3]", "sweep.seeds=3",
                                 "seed=5"])
    assert cfg.sweep.size == 12 and cfg.sweep.active
    members = cfg.sweep.members(cfg.seed)
    assert members[0] == (5, {"reward.sigma": 1.0, "algo.learning_rate": 3e-4})
    assert members[2] == (7, {"reward.sigma": 1.0, "algo.learning_rate": 3e-4})
    assert members[3] == (5, {"reward.sigma": 1.0, "algo.learning_rate": 1e-3})
    assert members[11] == (7, {"reward.sigma": 0.1, "algo.learning_rate": 1e-3})
    single = config.member_config(cfg, 4)
    assert (single.seed, single.num_envs, single.sweep) == (6, 8, SweepConfig())
    assert single.algo.learning_rate == 1e-3 and single.sage.reward.sigma == 1.0
    assert config.from_mapping(config.to_mapping(cfg)) == cfg
    assert not config.from_overrides([]).sweep.active


def test_a_zip_sweep_pairs_its_lists_element_wise():
    cfg = config.from_overrides(["num_envs=96", "sweep.grid=zip", "sweep.seeds=2",
                                 "sweep.reward.alpha=[1,0.8,0.8]",
                                 "sweep.reward.lambda_shape=[0,1,5]",
                                 "sweep.reward.sigma=[1,1,0.1]"])
    assert cfg.sweep.size == 6
    assert [values for _, values in cfg.sweep.members(0)[::2]] == [
        {"reward.alpha": 1.0, "reward.lambda_shape": 0.0, "reward.sigma": 1.0},
        {"reward.alpha": 0.8, "reward.lambda_shape": 1.0, "reward.sigma": 1.0},
        {"reward.alpha": 0.8, "reward.lambda_shape": 5.0, "reward.sigma": 0.1}]
    assert config.member_config(cfg, 5).sage.reward.lambda_shape == 5.0
    assert config.from_mapping(config.to_mapping(cfg)) == cfg
    with pytest.raises(ConfigError, match=r"one length, got sweep.reward.alpha: 2, "
                                          r"sweep.reward.sigma: 3"):
        config.from_overrides(["sweep.grid=zip", "sweep.reward.alpha=[1,0.8]",
                               "sweep.reward.sigma=[1,0.5,0.1]"])
    with pytest.raises(ConfigError, match="settings repeat"):
        config.from_overrides(["sweep.grid=zip", "sweep.reward.alpha=[1,1]",
                               "sweep.reward.sigma=[1,1]"])
    with pytest.raises(ConfigError, match=r"sweep.grid 'diagonal' unknown; allowed: product, zip"):
        config.from_overrides(["sweep.grid=diagonal", "sweep.reward.alpha=[1,0.8]"])


@pytest.mark.parametrize("mapping,message", [
    ({"sweep": {"env": {"episode_steps": [10]}}}, r"unknown config key\(s\) \['sweep.env'\]"),
    ({"sweep": {"algo": {"gamma": [0.9]}}}, r"\['sweep.algo.gamma'\] cannot be swept; "
                                            r"sweepable: .*sweep.reward.sigma"),
    ({"sweep": {"reward": {"sigma": [1, 0]}}}, r"reward 'sigma' must be in \(0.0, inf\], got 0"),
    ({"sweep": {"reward": {"alpha": [0.5, "x"]}}}, r"'sweep.reward.alpha' must be float"),
    ({"sweep": {"seeds": 3}, "num_envs": 64}, r"num_envs \(64\) must be a multiple of the "
                                              r"sweep's 3"),
    ({"sweep": {"seeds": 2}, "num_envs": 16, "algo": {"group_size": 16}},
     r"num_envs / sweep members \(8\) must be a multiple of grpo group_size \(16\)"),
    ({"sweep": {"seeds": 2}, "warmup_from": "runs/x"}, r"warmup_from"),
])
def test_a_bad_sweep_is_refused_by_name(mapping, message):
    with pytest.raises(ConfigError, match=message):
        config.from_mapping(mapping)


def test_a_population_trains_each_member_with_its_values_and_resumes(tmp_path):
    """Two members (σ = 1 and 0.1) trained side by side: σ reaches each member's φ_prog, a cut
    run resumes to the same rows, and the run keeps a TensorBoard run per member and its
    sweep.json."""
    cfg = config.from_overrides([*TINY, "sweep.reward.sigma=[1,0.1]"])
    rows = loop.run(cfg, tmp_path / "pop", progress=False)
    assert [r["member"] for r in rows] == [0, 1] * 3
    by_member = [population.member_rows(rows, m) for m in range(2)]
    assert by_member[1][0]["sweep.reward.sigma"] == 0.1
    # φ_prog = exp(−0.5² / σ) with the drawer still closed: the member's own σ.
    assert by_member[0][0]["reward/phi_prog"] == pytest.approx(0.7788, abs=1e-3)
    assert by_member[1][0]["reward/phi_prog"] == pytest.approx(0.0821, abs=1e-3)

    # The cut and resumed runs reuse the population's compiled programs.
    with_run = lambda **run: dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, **run))  # noqa: E731
    loop.run(with_run(max_iterations=2), tmp_path / "cut", progress=False, plot=False)
    assert checkpoint.latest(tmp_path / "cut" / "checkpoints").name == (
        checkpoint.path_of(".", 2).name)
    resumed = loop.run(with_run(resume=str(tmp_path / "cut")), progress=False, plot=False)
    _assert_same_rows(rows, resumed)
    # Cut before its first checkpoint (a row half written): resumed from iteration 0.
    (tmp_path / "early").mkdir()
    shutil.copy(tmp_path / "pop" / "config.json", tmp_path / "early")
    (tmp_path / "early" / "metrics.jsonl").write_text('{"iteration": 0, "env_st')
    early = loop.run(with_run(resume=str(tmp_path / "early")), progress=False, plot=False)
    _assert_same_rows(rows, early)
    with pytest.raises(ConfigError, match="is a sweep of 2 members: name one, member=0..1"):
        loop.load_trained(tmp_path / "pop")

    boards = sorted(p.name for p in (tmp_path / "pop" / "tensorboard").iterdir())
    assert boards == ["sigma=0.1,seed=0", "sigma=1,seed=0"]
    summary = json.loads((tmp_path / "pop" / "sweep.json").read_text())
    assert [s["values"] for s in summary["settings"]] == [{"reward.sigma": 1.0},
                                                          {"reward.sigma": 0.1}]
    assert (tmp_path / "pop" / "sweep_curves.png").is_file()


@pytest.mark.heavy
def test_a_member_equals_its_single_run(tmp_path):
    """Member σ = 0.1 of a population of two and the ordinary run with its σ and seed: the
    same rows, and the sweep's checkpoint holds that run's policy."""
    cfg = config.from_overrides([*TINY, "sweep.reward.sigma=[1,0.1]"])
    rows = loop.run(cfg, tmp_path / "pop", progress=False, plot=False)
    single = loop.run(config.member_config(cfg, 1), tmp_path / "single", progress=False,
                      plot=False)
    _assert_same_rows(population.member_rows(rows, 1), single)
    _, member_params, step = loop.load_trained(tmp_path / "pop", member=1)
    _, single_params, _ = loop.load_trained(tmp_path / "single")
    assert step == 3
    for a, b in zip(jax.tree.leaves(member_params), jax.tree.leaves(single_params), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


def _assert_same_rows(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for k, v in y.items():
            if k != "steps_per_s" and v is not None:
                assert x[k] == pytest.approx(v, rel=1e-5, abs=1e-6), k


def test_the_summary_reports_steps_to_success_with_intervals_over_seeds():
    cfg = config.from_overrides(["num_envs=64", "sweep.reward.rho=[1,0.2]", "sweep.seeds=2"])
    curves = {0: [0.1, 0.85, 0.95], 1: [0.5, 0.9, 0.92], 2: [0.0, 0.1, 0.2], 3: [0.0, 0.0, 0.1]}
    rows = [{"member": m, "iteration": i, "env_steps": 100 * (i + 1), "success": s,
             "warmup": 0.0} for m, curve in curves.items() for i, s in enumerate(curve)]
    summary = population.summary(rows, cfg)
    assert summary["members"][0]["steps_to_80"] == 200
    assert summary["members"][1]["steps_to_90"] == 200
    assert summary["members"][2]["steps_to_80"] is None
    first, second = summary["settings"]
    assert first["values"] == {"reward.rho": 1.0} and first["seeds"] == [0, 1]
    assert first["steps_to_80"] == {"mean": 200.0, "ci95": 0.0, "reached": 2}
    # Final success: the mean of the last 3 rows of each seed (0.633, 0.773), t(1) = 12.706.
    assert first["final_success"]["mean"] == pytest.approx((1.9 + 2.32) / 6)
    assert first["final_success"]["ci95"] == pytest.approx(12.706 * (2.32 - 1.9) / 3 / 2,
                                                           rel=1e-3)
    assert second["steps_to_80"] == {"mean": None, "ci95": None, "reached": 0}
    # Paired by seed against the first setting: 0.1 − 0.633 and 0.033 − 0.773.
    assert second["vs_first"]["final_success"]["mean"] == pytest.approx(
        (0.3 - 1.9 + 0.1 - 2.32) / 6)
    assert second["vs_first"]["steps_to_80"] == {"mean": None, "ci95": None, "pairs": 0}
    assert first["vs_first"]["steps_to_80"] == {"mean": 0.0, "ci95": 0.0, "pairs": 2}
    table = population.table(summary)
    assert "| 0.2 | 2 | 0.067 ± 0.424 | — | 0/2 |" in table


def test_the_summary_reports_the_students_own_success_at_the_warm_ups_end():
    """Warm-up rows where the expert still drives (β > 0) are not the student's; the last
    warm-up row with β = 0 is, paired by seed against the first setting like the rest."""
    cfg = config.from_overrides(["num_envs=64", "sweep.reward.alpha=[1,0.8]", "sweep.seeds=2"])
    warm = {0: [(1.0, 0.99), (0.0, 0.6), (0.0, 0.7)], 1: [(1.0, 0.98), (0.0, 0.5), (0.0, 0.9)],
            2: [(1.0, 1.0), (0.0, 0.8), (0.0, 0.8)], 3: [(1.0, 0.97), (0.5, 0.95), (0.0, 0.6)]}
    rows = [{"member": m, "iteration": i, "env_steps": 100 * (i + 1), "success": s,
             "sft_beta": beta, "warmup": 1.0}
            for m, curve in warm.items() for i, (beta, s) in enumerate(curve)]
    rows += [{"member": m, "iteration": 3, "env_steps": 400, "success": 0.9, "warmup": 0.0}
             for m in warm]
    summary = population.summary(rows, cfg)
    assert [m["warmup_success"] for m in summary["members"]] == [0.7, 0.9, 0.8, 0.6]
    # The final success is the student's too: member 3's expert-driven row (β = 0.5) is out.
    assert summary["members"][3]["final_success"] == pytest.approx(0.75)
    first, second = summary["settings"]
    assert first["warmup_success"]["mean"] == pytest.approx(0.8)
    assert second["vs_first"]["warmup_success"]["mean"] == pytest.approx(-0.1)
    assert "| 0.8 | 2 | 0.700 ± 1.271 | " in population.table(summary)
    no_warmup = [r for r in rows if not r["warmup"]]
    assert "after the warm-up" not in population.table(population.summary(no_warmup, cfg))


def test_a_sweep_of_names_is_summarised_and_tabled_by_name():
    """sweep.sage.params sweeps names: the summary, the table and the label give them as
    they are (a number as its shortest form)."""
    cfg = config.from_overrides(["num_envs=64", "sage.expert=some/expert", "policy.kind=vla",
                                 "env.camera=true", "sweep.sage.params=[estimated,gt_all]",
                                 "sweep.reward.rho=[1,0.05]", "sweep.grid=zip"])
    rows = [{"member": m, "iteration": 0, "env_steps": 100, "success": 0.5, "warmup": 0.0}
            for m in range(2)]
    table = population.table(population.summary(rows, cfg))
    assert "| 1 | estimated | 1 |" in table and "| 0.05 | gt_all | 1 |" in table
    assert metrics.setting_label({"sage.params": "gt_k", "reward.rho": 1e-05}) == (
        "params=gt_k, rho=1e-05")


def test_the_one_line_summary_names_the_member_with_the_best_measured_success():
    """PPO's last iteration often ends no episode (its success is None): the best member is
    the one whose latest measured success is highest, not the last row's first member."""
    rows = [{"iteration": 0, "member": 0, "success": 0.1},
            {"iteration": 0, "member": 1, "success": 0.9},
            {"iteration": 1, "member": 0, "success": None},
            {"iteration": 1, "member": 1, "success": None}]
    line = loop.sweep_summary(rows, "runs/x", 2)
    assert line == "run: runs/x | sweep of 2 members | iterations 2 | best member 1 success 0.900"
    assert loop.sweep_summary([], "runs/x", 2).endswith("best member — success —")
