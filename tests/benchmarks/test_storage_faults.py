"""The storage-fault benchmark's cases: every corruption of a newest checkpoint falls back to
the previous one whole, and a full disk at every write site leaves the run directory as it
was (the error reaching the caller where training must stop)."""

import random

import numpy as np
import pytest

from benchmarks import storage_faults as sf

TREE = {"a": np.arange(64, dtype=np.float32), "b": {"c": np.ones((4, 4)), "d": np.int32(3)}}


@pytest.mark.parametrize("kind", ["truncate", "flip_leaf_byte", "drop_leaf"])
def test_a_damaged_newest_checkpoint_falls_back_whole(tmp_path, kind):
    rng = random.Random(0)
    outcomes = {sf.corruption_case(kind, TREE, tmp_path / "c", rng)["outcome"]
                for _ in range(5)}
    assert outcomes == {"fell_back"}


def test_a_flipped_file_byte_is_caught_or_harmless(tmp_path):
    rng = random.Random(1)
    rows = [sf.corruption_case("flip_file_byte", TREE, tmp_path / "c", rng) for _ in range(8)]
    assert sf.summary(rows)["flip_file_byte"]["failed"] == 0


def test_an_undetected_change_is_counted_as_failed(tmp_path, monkeypatch):
    # with the checksum check gone, a flipped data byte reads back changed: the case says so
    monkeypatch.setattr(sf.checkpoint, "digest", lambda step, leaves: "same")
    assert sf.corruption_case("flip_leaf_byte", TREE, tmp_path / "c",
                              random.Random(0))["outcome"] == "failed"


@pytest.mark.parametrize("site", sf.SITES)
def test_a_full_disk_leaves_the_run_directory_intact(tmp_path, site):
    rng = random.Random(2)
    rows = [sf.full_disk_case(site, TREE, lambda keys, params: None, None, tmp_path / "run",
                              rng) for _ in range(3)]
    counts = sf.summary(rows)[site]
    assert counts == {"cases": 3, "as_expected": 3, "intact": 3}
