"""The guidance speed-up study: the choice of setting and the paired ratio against the sparse
baseline, with seeds cut at their budget counted as such."""

import json
import math

import pytest

from experiments import guidance_speedup
from sage_jax.algos import config

ZIP = ["sweep.grid=zip", "sweep.seeds=2", "num_envs=96", "sweep.reward.lambda_shape=[0,1,5]",
       "sweep.sage.lambda_kcs=[0,0.5,0.5]"]


def _run(folder, task, overrides, reach_at, level=0.9):
    """A sweep run dir whose member m first reaches success `level` (from 0.1) at
    `reach_at[m]` env steps (None: never, in 10 iterations of 1 M)."""
    cfg = config.from_overrides([f"task={task}", *overrides])
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps(config.to_mapping(cfg)))
    rows = [{"member": m, "iteration": i, "env_steps": 1e6 * (i + 1), "warmup": 0.0,
             "success": level if at is not None and 1e6 * (i + 1) >= at else 0.1}
            for m, at in enumerate(reach_at) for i in range(10)]
    (folder / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return folder


def test_choose_takes_the_guided_setting_with_the_fewest_steps_counting_budgets(tmp_path):
    # members: (λ=0: seeds 0, 1), (λ=1: 0, 1), (λ=5: 0, 1)
    a = _run(tmp_path / "a", "drawer", ZIP, [3e6, 4e6, 1e6, None, 2e6, 2e6])
    b = _run(tmp_path / "b", "door", ZIP, [5e6, 5e6, 1e6, 1e6, 3e6, 3e6])
    best, ranked = guidance_speedup.choose([a, b])
    # λ=1: (1 + 10 + 1 + 1) / 4 = 3.25 M; λ=5: 2.5 M; the sparse λ=0 (4.25 M) is never chosen
    assert best == {"reward.lambda_shape": 5.0, "sage.lambda_kcs": 0.5}
    assert [round(mean / 1e6, 2) for _, mean, _ in ranked] == [2.5, 3.25, 4.25]
    assert guidance_speedup.overrides(best) == ("sweep.reward.lambda_shape=[0,5] "
                                                "sweep.sage.lambda_kcs=[0,0.5]")


def test_choose_refuses_runs_without_a_guided_setting(tmp_path):
    sparse = _run(tmp_path / "s", "drawer", ["sweep.seeds=2", "num_envs=64"], [1e6, 2e6])
    with pytest.raises(SystemExit, match="no guided setting"):
        guidance_speedup.choose([sparse])


def test_the_ratio_is_paired_by_seed_and_marks_cut_seeds(tmp_path):
    run = _run(tmp_path / "t", "laptop", ZIP[:3] + ["sweep.reward.lambda_shape=[0,5]",
                                                    "sweep.sage.lambda_kcs=[0,0.5]"],
               [4e6, None, 1e6, 2e6])
    terminal = _run(tmp_path / "term", "laptop", ["sweep.seeds=2", "num_envs=64",
                                                  "sage.reward.mode=sparse",
                                                  "sage.reward.success=terminal"], [None, 8e6])
    table = guidance_speedup.table([run, terminal])
    # ratios per seed 1/4 and 2/10 (seed 1's sparse cut at its 10 M budget)
    mean, lo, hi = guidance_speedup.ratio_interval([1e6, 2e6], [4e6, 10e6])
    assert mean == pytest.approx(math.sqrt(0.25 * 0.2))
    assert lo < mean < hi
    # both baselines reached 80 % on one seed, the per-step one sooner (4 M against 8 M)
    cell = f"{mean:.2f} ({lo:.2f}–{hi:.2f})"
    assert (f"| laptop | lambda_shape=5, lambda_kcs=0.5 | 4.00 / ≥10.00 | ≥10.00 / 8.00 | "
            f"1.00 / 2.00 | {cell} | {cell} (per step) |") in table
    assert f"over the 1 task(s) where it reached 80 % (laptop): mean {mean:.2f}" in table


def test_the_target_takes_the_stronger_baseline_and_only_tasks_it_finished(tmp_path):
    zip2 = ZIP[:3] + ["sweep.reward.lambda_shape=[0,5]", "sweep.sage.lambda_kcs=[0,0.5]"]
    never = _run(tmp_path / "a", "laptop", zip2, [None, None, 1e6, 1e6])
    term = _run(tmp_path / "b", "laptop", ["sweep.seeds=2", "num_envs=64",
                                            "sage.reward.success=terminal"], [4e6, 2e6])
    table = guidance_speedup.table([never, term])
    assert "(terminal) |" in table  # it reached 80 % on two seeds, the per-step one on none
    assert f"mean {math.sqrt(0.25 * 0.5):.2f}" in table
    alone = guidance_speedup.table([_run(tmp_path / "c", "bucket", zip2, [None, None, 1e6, None])])
    assert "nothing to be measured on" in alone
    # neither baseline reached it: the per-step one is the reference, whatever the budgets
    cut = _run(tmp_path / "d", "kettle", ["sweep.seeds=2", "num_envs=64",
                                           "sage.reward.success=terminal"], [None, None])
    both = guidance_speedup.table([_run(tmp_path / "e", "kettle", zip2, [None, None, 1e6, 1e6]),
                                   cut])
    assert "(per step) |" in both and "nothing to be measured on" in both


def test_a_figure_per_task_holds_every_arm(tmp_path, monkeypatch):
    zip2 = ZIP[:3] + ["sweep.reward.lambda_shape=[0,5]", "sweep.sage.lambda_kcs=[0,0.5]"]
    run = _run(tmp_path / "a", "laptop", zip2, [None, None, 1e6, 2e6])
    term = _run(tmp_path / "b", "laptop", ["sweep.seeds=2", "num_envs=64",
                                           "sage.reward.success=terminal"], [None, None])
    drawn = {}
    monkeypatch.setattr("sage_jax.io.plots.compare_runs",
                        lambda groups, path, title: drawn.update({path.name: groups}))
    guidance_speedup.figures([run, term], tmp_path / "fig")
    groups = drawn["laptop.png"]
    assert sorted(groups) == ["guided: lambda_shape=5, lambda_kcs=0.5",
                              "sparse, per-step success", "sparse, terminal success"]
    assert [len(runs) for _, runs in sorted(groups.items())] == [2, 2, 2]
    assert all(len(rows) == 10 for runs in groups.values() for rows in runs)


def test_a_longer_baseline_run_replaces_the_zips_sparse_setting(tmp_path):
    zip2 = ZIP[:3] + ["sweep.reward.lambda_shape=[0,5]", "sweep.sage.lambda_kcs=[0,0.5]"]
    short = _run(tmp_path / "a", "window", zip2, [None, None, 1e6, 2e6])  # sparse cut at 10 M
    longer = _run(tmp_path / "b", "window", ["sweep.seeds=2", "num_envs=64",
                                             "sweep.reward.lambda_shape=[0]"], [None, 4e6])
    rows = [json.loads(line) for line in (longer / "metrics.jsonl").read_text().splitlines()]
    more = [{**r, "iteration": r["iteration"] + 10, "env_steps": r["env_steps"] + 10e6,
             "success": 0.9 if r["member"] == 1 else 0.1} for r in rows]
    (longer / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows + more))
    table = guidance_speedup.table([short, longer])
    # seed 0 never reached 80 % in the longer run's 20 M, seed 1 did at 4 M
    assert "| window | lambda_shape=5, lambda_kcs=0.5 | ≥20.00 / 4.00 | — | 1.00 / 2.00 |" in table
    assert f"mean {math.sqrt(1 / 20 * 2 / 4):.2f} (target ≤ 0.33)" in table
    assert "window" in guidance_speedup.table([longer, short])  # order does not matter


def test_a_guided_sweep_on_its_own_is_paired_with_the_baseline_beside_it(tmp_path):
    guided = _run(tmp_path / "g", "wardrobe", ["sweep.seeds=2", "num_envs=64",
                                               "sweep.reward.lambda_shape=[5]"], [2e6, 4e6])
    sparse = _run(tmp_path / "s", "wardrobe", ["sweep.seeds=2", "num_envs=64",
                                               "sweep.reward.lambda_shape=[0]"], [None, 8e6])
    table = guidance_speedup.table([guided, sparse])
    assert "| wardrobe | lambda_shape=5 | ≥10.00 / 8.00 | — | 2.00 / 4.00 |" in table


def test_budgets_pair_each_setting_with_the_first_at_every_logged_budget(tmp_path):
    # settings: λ=0 (seeds 0, 1) reach 80 % at 2 M; λ=1 at 1 M; λ=5 never
    run = _run(tmp_path / "w", "microwave", ZIP, [2e6, 2e6, 1e6, 1e6, None, None])
    cfg, rows = guidance_speedup.load(run)
    (sooner, early), (never, late) = guidance_speedup.budget_deltas(cfg, rows)
    assert sooner == {"reward.lambda_shape": 1.0, "sage.lambda_kcs": 0.5}
    assert [round(d[1], 6) for d in early] == [0.8] + [0.0] * 9
    assert [round(d[1], 6) for d in late] == [0.0] + [-0.8] * 9
    text = guidance_speedup.budgets([run])
    assert "| microwave | lambda_shape=1, lambda_kcs=0.5 | +0.000 ± 0.000 |" in text
    assert text.splitlines()[2].endswith("| 0 of 10 |")
    assert text.splitlines()[3].endswith("| -0.800 ± 0.000 (2.00) | 9 of 10 |")


def test_the_threshold_moves_the_level_steps_are_counted_to(tmp_path):
    # every arm levels off at 0.5: nothing reaches 80 %, so only a lower level measures speed
    zip2 = ZIP[:3] + ["sweep.reward.lambda_shape=[0,5]", "sweep.sage.lambda_kcs=[0,0.5]"]
    run = _run(tmp_path / "s", "storage_furniture", zip2, [8e6, 6e6, 2e6, 3e6], level=0.5)
    assert "nothing to be measured on" in guidance_speedup.table([run])
    table = guidance_speedup.table([run], threshold=0.4)
    mean = math.sqrt(2 / 8 * 3 / 6)
    assert "| 8.00 / 6.00 | — | 2.00 / 3.00 |" in table
    assert f"where it reached 40 % (storage_furniture): mean {mean:.2f}" in table
    best, _ = guidance_speedup.choose([run], threshold=0.4)
    assert best == {"reward.lambda_shape": 5.0, "sage.lambda_kcs": 0.5}
    with pytest.raises(SystemExit):
        guidance_speedup.main(["table", str(run), "--threshold", "80"])


def test_parts_splits_each_members_final_success_by_target_part(tmp_path):
    zip2 = ZIP[:3] + ["sweep.reward.lambda_shape=[0,5]", "sweep.sage.lambda_kcs=[0,0.5]"]
    run = _run(tmp_path / "s", "storage_furniture", zip2, [None, None, 1e6, 1e6], level=0.6)
    lines = (run / "metrics.jsonl").read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    for r in rows:  # the drawers succeed as often as the whole; the door only on member 3
        r["success/open_the_cabinet_door"] = 0.3 if r["member"] == 3 else None
        r["success/open_the_upper_drawer"] = r["success/open_the_lower_drawer"] = r["success"]
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    text = guidance_speedup.parts([run])
    assert "| task | setting | seed | open the upper drawer | open the lower drawer | " \
           "open the cabinet door | all parts |" in text
    assert "| storage_furniture | sparse | 0 | 0.100 | 0.100 | — | 0.100 |" in text
    # "all parts" is the mean over the parts, not over the episodes: (0.6 + 0.6 + 0.3) / 3.
    assert ("| storage_furniture | lambda_shape=5, lambda_kcs=0.5 | 1 | 0.600 | 0.600 | 0.300 "
            "| 0.500 |") in text
    assert ("| storage_furniture | lambda_shape=5, lambda_kcs=0.5 | mean | 0.600 ± 0.000 | "
            "0.600 ± 0.000 | 0.300 | 0.550 ± 0.635 |") in text
    # Each part's first iteration at the threshold, and how many seeds got there.
    text = guidance_speedup.parts([run], threshold=0.25)
    assert "| open the cabinet door: M steps to 0.25 |" in text
    assert ("| storage_furniture | lambda_shape=5, lambda_kcs=0.5 | 0 | 0.600 | 0.600 | — | "
            "0.600 | 1.00 | 1.00 | — |") in text
    assert text.count("| 2/2 seeds | 2/2 seeds | 1/2 seeds |") == 1
    assert text.count("| 0/2 seeds | 0/2 seeds | 0/2 seeds |") == 1  # sparse: 0.1 throughout
    drawer = _run(tmp_path / "d", "drawer", zip2, [None, None, 1e6, 1e6])
    assert guidance_speedup.parts([drawer]) == "no run logged success per part"


def test_a_several_part_runs_success_is_read_as_the_mean_over_its_parts():
    # An iteration whose episodes fell mostly on the two solved drawers: 0.82 over episodes,
    # but the door is shut, so the task's success is 2/3 and 80 % is not reached.
    row = {"env_steps": 1e6, "success": 0.82, "success/open_the_upper_drawer": 1.0,
           "success/open_the_lower_drawer": 1.0, "success/open_the_cabinet_door": 0.0}
    assert guidance_speedup.success_over_parts(row)["success"] == pytest.approx(2 / 3)
    nan_door = {**row, "success/open_the_cabinet_door": float("nan")}
    assert guidance_speedup.success_over_parts(nan_door)["success"] == 1.0
    single = {"env_steps": 1e6, "success": 0.82}
    assert guidance_speedup.success_over_parts(single) == single
