"""The learning benchmark's sweep bookkeeping: finished runs are skipped, cut ones redone."""

import json
import sys

from benchmarks import learning


def _sweep(monkeypatch, out, trained: list) -> None:
    """Run learning.main over two seeds of one variant with a shared warm-up, recording the
    runs it trains (the training itself replaced by a stand-in that writes a metrics row)."""
    def fake_run(out_dir, name, overrides, warm_dir):
        (out_dir / name).mkdir(parents=True, exist_ok=True)
        (out_dir / name / "metrics.jsonl").write_text("{}\n")
        trained.append(name)
        return {"final_success": 1.0}

    monkeypatch.setattr(learning, "benchmark_run", fake_run)
    monkeypatch.setattr(learning, "shared_warmup", lambda run_dir, overrides: None)
    monkeypatch.setattr(sys, "argv", ["learning", "--variants", "sage", "--seeds", "0", "1",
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


def test_a_cut_run_is_started_from_an_empty_dir(tmp_path, monkeypatch):
    """benchmark_run clears the run dir before training (metrics rows are appended)."""
    run_dir = tmp_path / "drawer-grpo-sage-s0"
    run_dir.mkdir()
    (run_dir / "metrics.jsonl").write_text('{"iteration": 0}\n')
    seen = {}

    def fake_loop_run(cfg, path, resolved, **kwargs):
        seen["left"] = sorted(p.name for p in path.iterdir()) if path.exists() else []
        return [{"iteration": 0, "steps_per_s": 1.0, "env_steps": 1, "success": 0.5}]

    monkeypatch.setattr(learning.loop, "run", fake_loop_run)
    learning.benchmark_run(tmp_path, run_dir.name, ["task=drawer", "algo=grpo"], None)
    assert seen["left"] == []
