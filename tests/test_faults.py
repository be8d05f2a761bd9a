"""Faults a run must survive: a corrupt newest checkpoint, a full disk at each write site, a
write cut by a kill, and a second run on a run directory in use."""

import errno
import os
import pathlib
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from sage_jax.io import checkpoint, lock
from sage_jax.io.metrics import MetricsLog

TREE = {"a": np.arange(6, dtype=np.float32), "b": {"c": np.ones((2, 2))}}


def _two_checkpoints(directory):
    checkpoint.save(directory, 1, TREE)
    return checkpoint.save(directory, 2, {"a": TREE["a"] + 1, "b": TREE["b"]})


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _flip_a_byte(path):
    """One byte of leaf `a`'s data changed, the archive still a valid zip."""
    with zipfile.ZipFile(path) as z:
        arrays = {name: z.read(name) for name in z.namelist()}
    data = bytearray(arrays["leaf_0.npy"])
    data[-1] ^= 0xFF
    arrays["leaf_0.npy"] = bytes(data)
    with zipfile.ZipFile(path, "w") as z:
        for name, raw in arrays.items():
            z.writestr(name, raw)


def _drop_a_leaf(path):
    with zipfile.ZipFile(path) as z:
        arrays = {name: z.read(name) for name in z.namelist() if name != "leaf_1.npy"}
    with zipfile.ZipFile(path, "w") as z:
        for name, raw in arrays.items():
            z.writestr(name, raw)


@pytest.mark.parametrize("corrupt,reason", [(_truncate, "cannot read checkpoint"),
                                            (_flip_a_byte, "checksum mismatch"),
                                            (_drop_a_leaf, "checksum mismatch")])
def test_a_corrupt_newest_checkpoint_falls_back_to_the_previous(tmp_path, corrupt, reason):
    newest = _two_checkpoints(tmp_path)
    corrupt(newest)
    path, skipped = checkpoint.newest_good(tmp_path)
    assert path == checkpoint.path_of(tmp_path, 1)
    assert len(skipped) == 1 and reason in skipped[0] and newest.name in skipped[0]
    step, tree = checkpoint.load(path, TREE)
    assert step == 1
    np.testing.assert_array_equal(tree["a"], TREE["a"])
    with pytest.raises(checkpoint.CheckpointError, match=reason):
        checkpoint.load(newest, TREE)


def test_no_good_checkpoint_says_why_each_was_skipped(tmp_path):
    newest = _two_checkpoints(tmp_path)
    _truncate(newest)
    _flip_a_byte(checkpoint.path_of(tmp_path, 1))
    with pytest.raises(checkpoint.CheckpointError,
                       match=r"no readable checkpoint .*cannot read.*checksum mismatch"):
        checkpoint.newest_good(tmp_path)


def _full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("site", ["numpy.savez", "os.fsync", "os.replace"])
def test_a_full_disk_while_checkpointing_leaves_the_earlier_ones_whole(tmp_path, monkeypatch,
                                                                       site):
    checkpoint.save(tmp_path, 1, TREE, keep=1)
    monkeypatch.setattr(site, _full_disk)
    with pytest.raises(OSError, match="No space left"):
        checkpoint.save(tmp_path, 2, TREE, keep=1)
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt_00000001.npz"]  # no temp file
    assert checkpoint.load(checkpoint.newest_good(tmp_path)[0], TREE)[0] == 1


def test_a_checkpoint_that_does_not_read_back_deletes_nothing(tmp_path, monkeypatch):
    checkpoint.save(tmp_path, 1, TREE, keep=1)
    real_replace = os.replace

    def replace_then_lose_half(src, dst):
        real_replace(src, dst)
        _truncate(pathlib.Path(dst))

    monkeypatch.setattr("os.replace", replace_then_lose_half)
    with pytest.raises(checkpoint.CheckpointError, match="cannot read"):
        checkpoint.save(tmp_path, 2, TREE, keep=1)
    monkeypatch.undo()
    assert checkpoint.newest_good(tmp_path)[0] == checkpoint.path_of(tmp_path, 1)


def test_a_full_disk_while_logging_a_row_leaves_the_log_as_it_was(tmp_path, monkeypatch):
    log = MetricsLog(tmp_path / "metrics.jsonl")
    log.write({"iteration": 0, "success": 0.5})
    before = log.path.read_bytes()

    class HalfWritten:
        """A file whose write puts down half the line, then fails (ENOSPC)."""

        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def tell(self):
            return self.f.tell()

        def truncate(self, size):
            return self.f.truncate(size)

        def write(self, data):
            self.f.write(data[: len(data) // 2])
            _full_disk()

    real_open = open
    monkeypatch.setattr("builtins.open", lambda *a, **k: HalfWritten(real_open(*a, **k)))
    with pytest.raises(OSError, match="No space left"):
        log.write({"iteration": 1, "success": 0.75})
    monkeypatch.undo()
    assert log.path.read_bytes() == before


def test_a_row_cut_short_by_a_kill_is_not_read(tmp_path):
    log = MetricsLog(tmp_path / "metrics.jsonl")
    log.write({"iteration": 0})
    with open(log.path, "a") as f:
        f.write('{"iteration": 1, "succ')
    assert log.read() == [{"iteration": 0}]
    log.truncate(1)
    log.write({"iteration": 1})
    assert [r["iteration"] for r in log.read()] == [0, 1]


def test_a_run_directory_in_use_is_refused_with_the_holders_pid(tmp_path):
    with lock.hold(tmp_path):
        with pytest.raises(lock.RunLockError, match=f"in use by process {os.getpid()}"):
            with lock.hold(tmp_path):
                pass
    with lock.hold(tmp_path):  # released at the end of the block
        pass


def test_a_lock_left_by_a_killed_run_is_taken_over(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from sage_jax.io import lock\n"
         f"with lock.hold({str(tmp_path)!r}):\n print('held', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(lock.RunLockError, match=f"process {holder.pid}"):
        with lock.hold(tmp_path):
            pass
    holder.kill()
    holder.wait()
    with lock.hold(tmp_path) as path:  # the file is still there, with the dead pid: taken over
        assert path.read_text().strip() == str(os.getpid())


def test_train_py_refuses_a_run_directory_in_use(tmp_path):
    from sage_jax.algos import config, loop

    mapping = config.resolved(["task=drawer", f"run_dir={tmp_path}"])
    with lock.hold(tmp_path):
        with pytest.raises(SystemExit, match=f"{tmp_path} is in use by process {os.getpid()}"):
            loop.cli(mapping)


def test_a_write_cut_by_a_kill_leaves_a_temp_file_the_next_save_removes(tmp_path):
    checkpoint.save(tmp_path, 1, TREE)
    (tmp_path / "tmpcut.tmp").write_bytes(b"half a checkpoint")
    assert checkpoint.newest_good(tmp_path)[0] == checkpoint.path_of(tmp_path, 1)
    checkpoint.save(tmp_path, 2, TREE)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt_00000001.npz",
                                                          "ckpt_00000002.npz"]
