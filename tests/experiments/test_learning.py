"""The learning benchmark's sweep bookkeeping: finished runs are skipped, cut ones redone,
groups run side by side share one summary."""

import argparse
import dataclasses
import json
import multiprocessing
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from experiments import learning
from sage_jax.algos import config
from sage_jax.io import checkpoint


def _sweep(monkeypatch, out, trained: list, variants=("sage",)) -> None:
    """Run learning.main over two seeds with a shared warm-up, recording the runs it trains
    (the training replaced by stand-ins: a warm-up writes a checkpoint file where there is
    none, a run a metrics row)."""
    def fake_run(out_dir, name, overrides, warm_dir, *checkpointing):
        (out_dir / name).mkdir(parents=True, exist_ok=True)
        (out_dir / name / "metrics.jsonl").write_text("{}\n")
        trained.append(name)
        return {"final_success": 1.0}

    def fake_warmup(run_dir, overrides, started):
        final = run_dir / "checkpoints" / "final.npz"
        if not final.is_file():
            final.parent.mkdir(parents=True)
            final.write_bytes(run_dir.name.encode())
        return final

    monkeypatch.setattr(learning, "benchmark_run", fake_run)
    monkeypatch.setattr(learning, "shared_warmup", fake_warmup)
    monkeypatch.setattr(sys, "argv", ["learning", "--variants", *variants, "--seeds", "0", "1",
                                      "--shared-warmup", "--out", str(out)])
    learning.main()


def test_a_sweep_run_again_trains_only_what_it_had_not_finished(tmp_path, monkeypatch):
    out = tmp_path / "sweep"
    trained = []
    _sweep(monkeypatch, out, trained)
    assert trained == ["drawer-grpo-sage-s0", "drawer-grpo-sage-s1"]
    summary = json.loads((out / "summary.json").read_text())
    assert [s["run"] for s in summary] == trained
    assert all(s["overrides"][-1] == f"warmup_from={out}/drawer-grpo-warmup-s{s['seed']}"
               for s in summary)

    # seed 1 was cut: its row is gone from the summary, its run dir is left half written
    json.dump(summary[:1], open(out / "summary.json", "w"))
    trained.clear()
    _sweep(monkeypatch, out, trained)
    assert trained == ["drawer-grpo-sage-s1"]
    assert [s["run"] for s in json.loads((out / "summary.json").read_text())] == \
        ["drawer-grpo-sage-s0", "drawer-grpo-sage-s1"]


def test_each_arm_records_the_digest_of_the_warm_up_it_started_from(tmp_path, monkeypatch):
    _sweep(monkeypatch, tmp_path, [])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert [s["warmup_digest"] for s in summary] == [
        learning.file_digest(tmp_path / f"drawer-grpo-warmup-s{seed}/checkpoints/final.npz")
        for seed in (0, 1)]
    assert summary[0]["warmup_digest"] != summary[1]["warmup_digest"]


def test_an_arm_is_refused_a_warm_up_its_finished_siblings_did_not_start_from(tmp_path,
                                                                             monkeypatch):
    """A new arm beside finished ones must start from their warm-up, or they would differ in
    more than RL."""
    _sweep(monkeypatch, tmp_path, [])
    (tmp_path / "drawer-grpo-warmup-s0/checkpoints/final.npz").write_bytes(b"another warm-up")
    trained = []
    with pytest.raises(SystemExit, match=r"drawer-grpo-sage-s0 started from another warm-up"):
        _sweep(monkeypatch, tmp_path, trained, variants=("sage", "no_align"))
    assert trained == []


def test_a_lost_warm_up_is_not_run_again_under_arms_that_started_from_it(tmp_path,
                                                                        monkeypatch):
    """A GPU warm-up run again is another one: the arms that started from the lost one are
    named, and nothing is trained."""
    monkeypatch.setattr(learning.loop, "run", lambda *a, **k: pytest.fail("trained"))
    with pytest.raises(SystemExit, match=r"drawer-grpo-sage-s1 started from the warm-up in "
                                         r".*warm, whose checkpoint .* is gone"):
        learning.shared_warmup(tmp_path / "warm", ["task=drawer", "algo=grpo"],
                               ["drawer-grpo-sage-s1"])


def test_a_lost_deterministic_warm_up_is_run_again_under_its_arms(tmp_path, monkeypatch):
    """With deterministic=true the warm-up run again is the same one (its digest is then
    checked against the arms')."""
    ran = []
    monkeypatch.setattr(learning.loop, "run", lambda *a, **k: ran.append(a[1]))
    final = learning.shared_warmup(tmp_path / "warm", ["task=drawer", "algo=grpo",
                                                       "deterministic=true"],
                                   ["drawer-grpo-sage-s1"])
    assert ran == [tmp_path / "warm"]
    assert final.parent == tmp_path / "warm" / "checkpoints"


def test_a_run_recorded_with_its_overrides_in_another_order_is_finished():
    row = {"run": "r", "overrides": ["task=drawer", "seed=1", "num_envs=16"]}
    assert learning.finished([row], "r", ["task=drawer", "num_envs=16", "seed=1"])
    assert not learning.finished([row], "r", ["task=drawer", "num_envs=32", "seed=1"])
    assert not learning.finished([row], "other", ["task=drawer", "seed=1", "num_envs=16"])
    gone = {"run": "r", "overrides": ["task=drawer", "no_such_key=1"]}
    assert not learning.finished([gone], "r", ["task=drawer"])


def test_the_ablation_recipe_is_the_config_the_recorded_ablation_ran():
    """`recipe=vla_ablation` resolves to the configs of the committed seed-2 rows (written out
    key by key), so a sweep given the recipe skips them."""
    folder = pathlib.Path(learning.__file__).parent / "results/ablation_seeds/s2"
    summary = json.loads((folder / "summary.json").read_text())
    assert len(summary) == 8
    for row in summary:
        overrides = learning.run_overrides("drawer", row["algo"], row["variant"], row["seed"],
                                           ["recipe=vla_ablation", "ppo:algo.rollout_steps=100"])
        overrides.append(row["overrides"][-1])  # warmup_from=<the sweep's warm-up>
        assert overrides != row["overrides"]
        assert learning.finished(summary, row["run"], overrides)


def _cut_run(run_dir: pathlib.Path, overrides: list[str], digest: str, iteration: int) -> None:
    """A run dir as a benchmark run of `overrides` leaves it when cut after `iteration`."""
    checkpoint.save(run_dir / "checkpoints", iteration, {"state": np.zeros(2)})
    (run_dir / "config.json").write_text(json.dumps(config.resolved(overrides)))
    (run_dir / "warmup_digest").write_text(digest)
    (run_dir / "metrics.jsonl").write_text('{"iteration": 0}\n')


def _fake_loop_run(seen: dict):
    """loop.run's stand-in: records what the run dir held and how it was called; six rows
    past the warm-up."""
    def fake(cfg, path, **kwargs):
        seen["left"] = sorted(p.name for p in path.iterdir()) if path.exists() else []
        seen.update(dataclasses.asdict(cfg.run))
        return [{"iteration": i, "steps_per_s": 1.0, "env_steps": i + 1, "success": 0.5}
                for i in range(cfg.sft.iterations + 6)]
    return fake


def test_a_cut_run_without_a_checkpoint_is_started_from_an_empty_dir(tmp_path, monkeypatch):
    """benchmark_run clears the run dir before training (metrics rows are appended)."""
    run_dir = tmp_path / "drawer-grpo-sage-s0"
    run_dir.mkdir()
    (run_dir / "metrics.jsonl").write_text('{"iteration": 0}\n')
    seen = {}
    monkeypatch.setattr(learning.loop, "run", _fake_loop_run(seen))
    row = learning.benchmark_run(tmp_path, run_dir.name, ["task=drawer", "algo=grpo"], None)
    assert seen["left"] == [] and not seen["resume"]
    assert "resumed_at" not in row


def test_a_cut_run_goes_on_from_its_last_checkpoint(tmp_path, monkeypatch):
    overrides = ["task=drawer", "algo=grpo", f"warmup_from={tmp_path / 'warm'}"]
    run_dir = tmp_path / "drawer-grpo-sage-s0"
    _cut_run(run_dir, overrides, "abc", iteration=3)
    seen = {}
    monkeypatch.setattr(learning.loop, "run", _fake_loop_run(seen))
    row = learning.benchmark_run(tmp_path, run_dir.name, overrides, tmp_path / "warm", "abc",
                                 checkpoint_every=2)
    assert seen["resume"] and seen["warmup_from"] is None and seen["checkpoint_every"] == 2
    assert "metrics.jsonl" in seen["left"]
    assert row["resumed_at"] == 3
    assert row["seconds_to_80"] is None and row["first_iteration_s"] > 0


@pytest.mark.parametrize("change", ["config", "warm-up"])
def test_a_cut_run_of_another_config_or_warm_up_is_started_again(tmp_path, monkeypatch, change):
    overrides = ["task=drawer", "algo=grpo", f"warmup_from={tmp_path / 'warm'}"]
    run_dir = tmp_path / "drawer-grpo-sage-s0"
    _cut_run(run_dir, [*overrides, "seed=7"] if change == "config" else overrides, "abc", 3)
    seen = {}
    monkeypatch.setattr(learning.loop, "run", _fake_loop_run(seen))
    row = learning.benchmark_run(tmp_path, run_dir.name, overrides, tmp_path / "warm",
                                 "abc" if change == "config" else "def")
    assert not seen["resume"] and seen["warmup_from"] == str(tmp_path / "warm")
    assert seen["left"] == ["warmup_digest"]
    assert (run_dir / "warmup_digest").read_text() == ("abc" if change == "config" else "def")
    assert "resumed_at" not in row


def test_jobs_run_each_group_in_its_own_process_seed_by_seed(tmp_path, monkeypatch):
    commands = []

    def fake_subprocess_run(command):
        commands.append(command)
        return subprocess.CompletedProcess(command, 1 if "grpo" in command else 0)

    monkeypatch.setattr(learning.subprocess, "run", fake_subprocess_run)
    monkeypatch.setattr(sys, "argv", [
        "learning", "--algos", "ppo", "grpo", "--variants", "sage", "gt_k", "--seeds", "1", "2",
        "--shared-warmup", "--jobs", "2", "--out", str(tmp_path), "--set", "num_envs=8"])
    with pytest.raises(SystemExit, match="drawer-grpo-s1, drawer-grpo-s2"):
        learning.main()
    assert sorted(map(tuple, commands)) == sorted(tuple(learning.group_command(
        argparse.Namespace(variants=["sage", "gt_k"], out=str(tmp_path), shared_warmup=True,
                           checkpoint_every=5, set=["num_envs=8"]), "drawer", algo, seed))
        for algo, seed in [("ppo", 1), ("grpo", 1), ("ppo", 2), ("grpo", 2)])
    assert learning.groups(["drawer"], ["ppo", "grpo"], [1, 2]) == [
        ("drawer", "ppo", 1), ("drawer", "grpo", 1), ("drawer", "ppo", 2), ("drawer", "grpo", 2)]
    one = learning.group_command(argparse.Namespace(
        variants=["sage"], out="o", shared_warmup=False, checkpoint_every=2, set=["a=1", "b=2"]),
        "door", "ppo", 3)
    assert one[1:] == ["-m", "experiments.learning", "--tasks", "door", "--algos", "ppo",
                       "--seeds", "3", "--variants", "sage", "--out", "o", "--checkpoint-every",
                       "2", "--set", "a=1", "b=2"]


def _record_rows(summary_path: str, worker: int, start) -> None:
    start.wait()
    for i in range(100):
        learning.record(pathlib.Path(summary_path), {"run": f"w{worker}-{i}"})


def test_processes_recording_into_one_summary_keep_every_row(tmp_path):
    summary = tmp_path / "summary.json"
    learning.record(summary, {"run": "w0-0", "stale": True})
    spawn = multiprocessing.get_context("spawn")
    start = spawn.Barrier(4)
    workers = [spawn.Process(target=_record_rows, args=(str(summary), w, start))
               for w in range(4)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    rows = json.loads(summary.read_text())
    assert sorted(r["run"] for r in rows) == sorted(f"w{w}-{i}" for w in range(4)
                                                    for i in range(100))
    assert not any(r.get("stale") for r in rows)


def test_an_algo_prefixed_override_applies_to_that_algos_runs_only():
    extra = ["num_envs=8", "ppo:algo.rollout_steps=100", "grpo:algo.group_size=4",
             "sage.expert=a:b"]
    assert learning.run_overrides("drawer", "ppo", "concept", 0, extra)[-3:] == [
        "num_envs=8", "algo.rollout_steps=100", "sage.expert=a:b"]
    assert learning.run_overrides("drawer", "grpo", "concept", 0, extra)[-3:] == [
        "num_envs=8", "algo.group_size=4", "sage.expert=a:b"]


def test_an_unknown_algo_prefix_is_refused_by_name(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(sys, "argv", ["learning", "--out", str(tmp_path),
                                      "--set", "ppoo:algo.rollout_steps=100"])
    with pytest.raises(SystemExit):
        learning.main()
    assert "'ppoo' is no algo; allowed prefixes: grpo, ppo" in capsys.readouterr().err
