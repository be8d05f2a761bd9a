"""The ablation table: each (algo, arm)'s seeds averaged, its hand-over the first student row."""

import json

import pytest

from experiments import ablation_table
from sage_jax.algos import config


def _sweep(folder, algo, arm, finals, digest=None, task="drawer"):
    """A learning-benchmark folder: one run per seed, a warm-up row (β = 0.5) then RL rows."""
    summary = []
    for seed, final in enumerate(finals):
        run = f"{task}-{algo}-{arm}-s{seed}"
        (folder / run).mkdir(parents=True)
        rows = [{"iteration": 0, "warmup": 1.0, "sft_beta": 0.5, "success": 0.99},
                {"iteration": 1, "warmup": 0.0, "success": 0.1 * (seed + 1)},
                {"iteration": 2, "warmup": 0.0, "success": final}]
        (folder / run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        summary.append({"run": run, "task": task, "algo": algo, "variant": arm, "seed": seed,
                        "final_success": final, "warmup_digest": digest,
                        "steps_to_90": 1e6 * (seed + 1) if final >= 0.9 else None})
    (folder / "summary.json").write_text(json.dumps(summary))


def test_the_table_averages_each_arms_seeds(tmp_path):
    _sweep(tmp_path / "grpo", "grpo", "sage", [0.6, 0.8, 1.0])
    _sweep(tmp_path / "ppo", "ppo", "gt_all", [0.5])
    lines = ablation_table.table(ablation_table.runs_of([tmp_path / "grpo", tmp_path / "ppo"]))
    by_arm = {(x["algo"], x["arm"]): x for x in lines}
    assert set(by_arm) == {("grpo", "sage"), ("ppo", "gt_all")}
    grpo = by_arm["grpo", "sage"]
    assert grpo["seeds"] == [0, 1, 2]
    assert grpo["final_mean"] == pytest.approx(0.8)
    assert grpo["final_std"] == pytest.approx(0.1633, abs=1e-4)
    assert grpo["handover_mean"] == pytest.approx(0.2)  # the first RL rows: 0.1, 0.2, 0.3
    assert grpo["curve_mean_mean"] == pytest.approx(0.5)  # (0.1 + 0.6 + 0.2 + 0.8 + ...) / 6
    assert grpo["steps_to_90_mean"] is None  # two seeds never reach 90 %
    assert grpo["paper"] == 0.79
    table = ablation_table.markdown(lines)
    assert ("| drawer | grpo | sage | 3 | 20.0 % | 0.600 / 0.800 / 1.000 | 0.800 ± 0.163 | "
            "0.500 | — | 0.79 |") in table
    _sweep(tmp_path / "fast", "grpo", "gt_k", [0.9, 0.95])
    fast = ablation_table.table(ablation_table.runs_of([tmp_path / "fast"]))[0]
    assert fast["steps_to_90_mean"] == pytest.approx(1.5e6)
    assert "| 1.50 M | 0.82 |" in ablation_table.markdown([fast])


def test_each_arm_is_set_against_sage_of_the_same_seed(tmp_path):
    _sweep(tmp_path / "sage", "ppo", "sage", [0.9, 0.7, 0.8])
    _sweep(tmp_path / "gt_k", "ppo", "gt_k", [0.96, 0.4])  # seeds 0 and 1 only
    _sweep(tmp_path / "grpo", "grpo", "gt_all", [0.5])  # no grpo sage: no pair
    runs = ablation_table.runs_of([tmp_path / "sage", tmp_path / "gt_k", tmp_path / "grpo"])
    [line] = ablation_table.paired(runs)
    assert (line["algo"], line["arm"], line["seeds"]) == ("ppo", "gt_k", [0, 1])
    assert line["final_success_delta"] == pytest.approx([0.06, -0.3])
    assert line["final_success_delta_mean"] == pytest.approx(-0.12)
    # the 95 % t-interval of two differences: t(1) = 12.706, sd 0.2546 / √2
    assert line["final_success_delta_ci95"] == pytest.approx(2.2871, abs=1e-4)
    assert line["curve_mean_delta"] == pytest.approx([0.03, -0.15])  # (0.1 + final) / 2
    assert line["paper_delta"] == pytest.approx(0.03)
    assert ("| drawer | ppo | gt_k | 2 | +6.0 / -30.0 | -12.0 ± 228.7 | -6.0 ± 114.4 | +3 |"
            in ablation_table.paired_markdown([line]))
    assert ablation_table.points(-0.0004) == "+0.0"


def test_tasks_are_kept_apart(tmp_path):
    _sweep(tmp_path / "door", "grpo", "sage", [0.6, 0.8], task="door")
    _sweep(tmp_path / "door_gt", "grpo", "gt_k", [0.7, 1.0], task="door")
    _sweep(tmp_path / "bucket", "grpo", "sage", [0.2, 0.4], task="bucket")
    _sweep(tmp_path / "bucket_gt", "grpo", "gt_k", [0.6, 0.4], task="bucket")
    runs = ablation_table.runs_of([tmp_path / d for d in ("door", "door_gt", "bucket",
                                                          "bucket_gt")])
    ablation_table.check_comparable(runs)  # the same (algo, arm, seed) in two tasks
    finals = {(x["task"], x["arm"]): x["final_mean"] for x in ablation_table.table(runs)}
    assert finals == pytest.approx({("door", "sage"): 0.7, ("door", "gt_k"): 0.85,
                                    ("bucket", "sage"): 0.3, ("bucket", "gt_k"): 0.5})
    deltas = {x["task"]: x["final_success_delta"] for x in ablation_table.paired(runs)}
    assert deltas["door"] == pytest.approx([0.1, 0.2])
    assert deltas["bucket"] == pytest.approx([0.4, 0.0])


def test_a_run_without_its_metrics_is_named(tmp_path):
    _sweep(tmp_path / "grpo", "grpo", "sage", [0.6])
    (tmp_path / "grpo" / "drawer-grpo-sage-s0" / "metrics.jsonl").unlink()
    with pytest.raises(SystemExit, match="names run drawer-grpo-sage-s0, which has no"):
        ablation_table.runs_of([tmp_path / "grpo"])


def test_arms_of_one_seed_from_different_warm_ups_are_refused(tmp_path):
    _sweep(tmp_path / "a", "grpo", "sage", [0.6], digest="aaaa")
    _sweep(tmp_path / "b", "grpo", "gt_all", [0.7], digest="bbbb")
    runs = ablation_table.runs_of([tmp_path / "a", tmp_path / "b"])
    with pytest.raises(SystemExit, match=r"drawer grpo seed 0: the arms started from different "
                                         r"warm-ups \(drawer-grpo-sage-s0 from aaaa; "
                                         r"drawer-grpo-gt_all-s0 from bbbb\)"):
        ablation_table.check_comparable(runs)
    _sweep(tmp_path / "c", "grpo", "no_align", [0.7], digest="aaaa")
    ablation_table.check_comparable(ablation_table.runs_of([tmp_path / "a", tmp_path / "c"]))


def test_a_run_given_twice_is_refused(tmp_path):
    _sweep(tmp_path / "a", "grpo", "sage", [0.6])
    _sweep(tmp_path / "b", "grpo", "sage", [0.6])
    with pytest.raises(SystemExit, match=r"drawer-grpo-sage-s0 is given twice"):
        ablation_table.check_comparable(ablation_table.runs_of([tmp_path / "a", tmp_path / "b"]))


def test_a_population_s_members_are_its_arms(tmp_path):
    """A train.py population whose members are the arms (sweep.sage.params, λ_a 0 for
    no_align) reads as one run per (arm, seed), paired with `sage` of its seed."""
    cfg = config.from_overrides([
        "task=bucket", "sage.expert=pretrained/concept_expert_h100_32", "policy.kind=vla",
        "env.camera=true", "sage.align=true", "num_envs=128", "sweep.grid=zip",
        "sweep.seeds=2", "sweep.sage.params=[estimated,estimated,gt_k,gt_all]",
        "sweep.sage.lambda_align=[0.5,0,0.5,0.5]"])
    (tmp_path / "config.json").write_text(json.dumps(config.to_mapping(cfg)))
    finals = [0.8, 0.6, 0.7, 0.5, 0.9, 0.9, 1.0, 0.8]  # members: arm-major, seeds 0 and 1
    rows = [{"member": m, "iteration": i, "env_steps": 1e5 * (i + 1), "warmup": 0.0,
             "success": final if i else 0.1} for m, final in enumerate(finals)
            for i in range(4)]
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    runs = ablation_table.runs_of([tmp_path])
    arms = {(r["variant"], r["seed"]): r["final_success"] for r in runs}
    assert arms == pytest.approx({("sage", 0): 0.8, ("sage", 1): 0.6, ("no_align", 0): 0.7,
                    ("no_align", 1): 0.5, ("gt_k", 0): 0.9, ("gt_k", 1): 0.9,
                    ("gt_all", 0): 1.0, ("gt_all", 1): 0.8})
    ablation_table.check_comparable(runs)
    pairs = {x["arm"]: x["final_success_delta"] for x in ablation_table.paired(runs)}
    assert pairs["no_align"] == pytest.approx([-0.1, -0.1])
    assert pairs["gt_k"] == pytest.approx([0.1, 0.3])
