"""TensorBoard writer framing, checkpoint errors, metrics log, learning-curve PNG."""

import gzip
import json
import struct

import jax.numpy as jnp
import pytest

from sage_jax.io import checkpoint, plots, tensorboard
from sage_jax.io.metrics import MetricsLog


def _read_events(path):
    """The Event protos of an event file, each record's length and data CRCs checked."""
    from tensorboardX.proto import event_pb2
    from tensorboardX.record_writer import masked_crc32c

    data = path.read_bytes()
    out, i = [], 0
    while i < len(data):
        (n,) = struct.unpack("<Q", data[i:i + 8])
        assert struct.unpack("<I", data[i + 8:i + 12])[0] == masked_crc32c(data[i:i + 8])
        body = data[i + 12:i + 12 + n]
        assert struct.unpack("<I", data[i + 12 + n:i + 16 + n])[0] == masked_crc32c(body)
        event = event_pb2.Event()
        event.ParseFromString(body)
        out.append(event)
        i += 16 + n
    return out


def test_scalar_writer_writes_events_tensorboard_reads(tmp_path):
    w = tensorboard.ScalarWriter(tmp_path)
    w.write(7, {"success": 0.5, "skipped": None, "no_episode": float("nan")})
    w.write(8, {"success": 0.75})
    version, *scalars = _read_events(w.path)  # on disk already: no close needed
    assert version.file_version == "brain.Event:2"
    assert [(e.step, e.summary.value[0].tag, e.summary.value[0].simple_value)
            for e in scalars] == [(7, "success", 0.5), (8, "success", 0.75)]


def test_checkpoint_errors_are_clear(tmp_path):
    path = checkpoint.save(tmp_path, 3, {"a": jnp.ones(2)})
    with pytest.raises(checkpoint.CheckpointError, match=r"\['a'\] is \[2\] there, \[3\] here"):
        checkpoint.load(path, {"a": jnp.ones(3)})
    with pytest.raises(checkpoint.CheckpointError, match="1 arrays, expected 2"):
        checkpoint.load(path, {"a": jnp.ones(2), "b": jnp.ones(2)})
    bad = tmp_path / "ckpt_00000009.npz"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(checkpoint.CheckpointError, match="cannot read checkpoint"):
        checkpoint.load(bad, {"a": jnp.ones(2)})


def test_checkpoints_keep_the_last_k(tmp_path):
    for step in range(5):
        checkpoint.save(tmp_path, step, {"a": jnp.full(2, step)}, keep=2)
    names = [p.name for p in checkpoint.list_checkpoints(tmp_path)]
    assert names == ["ckpt_00000003.npz", "ckpt_00000004.npz"]
    step, tree = checkpoint.load(tmp_path / names[-1], {"a": jnp.zeros(2)})
    assert step == 4 and float(tree["a"][0]) == 4


def test_metrics_log_truncates_for_resume(tmp_path):
    """Also: reading a log leaves the disk alone; the first row makes its folder."""
    assert MetricsLog(tmp_path / "absent" / "m.jsonl").read() == []
    assert not (tmp_path / "absent").exists()
    log = MetricsLog(tmp_path / "run" / "m.jsonl")
    for i in range(4):
        log.write({"iteration": i, "x": float("nan") if i == 1 else i})
    log.truncate(2)
    assert [r["iteration"] for r in log.read()] == [0, 1]
    assert log.read()[1]["x"] is None
    # A run kept with its rows gzipped reads the same.
    archived = tmp_path / "kept" / "m.jsonl"
    archived.parent.mkdir()
    archived.with_name("m.jsonl.gz").write_bytes(gzip.compress(log.path.read_bytes()))
    assert MetricsLog(archived).read() == log.read()
    assert MetricsLog(archived).exists() and not MetricsLog(tmp_path / "absent.jsonl").exists()


def test_a_run_kept_with_its_rows_gzipped_loads_as_a_run(tmp_path):
    """`plots.load_run` takes a run folder whose rows are only `metrics.jsonl.gz`."""
    (tmp_path / "config.json").write_text('{"task": "drawer", "algo": {"name": "grpo"}}')
    rows = [{"env_steps": 100, "success": 0.5}]
    (tmp_path / "metrics.jsonl.gz").write_bytes(gzip.compress(json.dumps(rows[0]).encode()))
    assert plots.load_run(tmp_path)[1] == rows
    (tmp_path / "metrics.jsonl.gz").unlink()
    with pytest.raises(FileNotFoundError, match="metrics.jsonl"):
        plots.load_run(tmp_path)


def test_learning_curve_png(tmp_path):
    rows = [{"env_steps": i * 100, "success": None if i % 2 else i / 10,
             "reward/reward": 0.1 * i} for i in range(10)]
    plots.learning_curve(rows, tmp_path / "curve.png", "drawer / grpo")
    assert (tmp_path / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _three_key_sweep(run_dir):
    """A sweep.json and metrics.jsonl of a 2 × 2 × 2 product grid, one seed per setting."""
    import itertools

    run_dir.mkdir()
    settings, log = [], MetricsLog(run_dir / "metrics.jsonl")
    for m, (a, s, r) in enumerate(itertools.product([0.8, 0.5], [1.0, 0.1], [1.0, 0.2])):
        reached = s == 0.1
        settings.append({"values": {"reward.alpha": a, "reward.sigma": s, "reward.rho": r},
                         "seeds": [0], "steps_to_80": {"mean": 1e6 * (1 + r) if reached else None,
                                                       "ci95": None, "reached": int(reached)}})
        for i in range(3):
            log.write({"member": m, "env_steps": 1000 * (i + 1), "steps_per_s": 100.0,
                       "success": 0.4 * i})
    members = [{"member": m, "values": s["values"]} for m, s in enumerate(settings)]
    (run_dir / "sweep.json").write_text(json.dumps(
        {"grid": "product", "members": members, "settings": settings}))


def test_sweep_heatmap_takes_its_axes_by_name(tmp_path):
    _three_key_sweep(tmp_path / "run")
    keys = ["reward.alpha", "reward.sigma", "reward.rho"]
    assert plots._axes_first(keys, ("sigma", "rho"), tmp_path) == [
        "reward.sigma", "reward.rho", "reward.alpha"]
    figures = plots.sweep_figures(tmp_path / "run", ("sigma", "rho"))
    assert [f.name for f in figures] == ["sweep_curves.png", "sweep_heatmap.png"]
    assert all(f.read_bytes()[:4] == b"\x89PNG" for f in figures)
    with pytest.raises(ValueError, match="beta: not swept .*swept: alpha, sigma, rho"):
        plots.sweep_figures(tmp_path / "run", ("sigma", "beta"))
