"""Atomic checkpoint writes and the refusal of corrupt or truncated files."""

from __future__ import annotations

import os

import pytest
import torch

from mappo_training import checkpoint as ck
from mappo_training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint

# The session's trained run is made once per worker: one worker runs the modules that read it.
pytestmark = pytest.mark.xdist_group("trained_run")


@pytest.fixture
def good(trained_run):
    return load_checkpoint(trained_run[0] / "checkpoint.pt")


@pytest.mark.slow
def test_round_trip(good, tmp_path):
    path = save_checkpoint(good, tmp_path / "c.pt")
    again = load_checkpoint(path)
    assert again["iteration"] == good["iteration"]
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]  # no temporary file left
    assert path.stat().st_mode & 0o777 == 0o644  # readable by others, not mkstemp's 0600


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_corrupt_file_raises_clear_error(good, tmp_path, damage):
    path = save_checkpoint(good, tmp_path / "c.pt")
    data = path.read_bytes()
    path.write_bytes({"truncate": data[: len(data) // 2], "garbage": b"not a checkpoint" * 100, "empty": b""}[damage])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_checkpoint(path)


def test_failed_write_leaves_previous_checkpoint(good, tmp_path, monkeypatch):
    path = save_checkpoint(good, tmp_path / "c.pt")
    before = path.read_bytes()
    real_save = torch.save

    def broken_save(obj, fh):  # a write that dies half-way
        real_save(obj, fh)
        fh.truncate(fh.tell() // 3)

    monkeypatch.setattr(ck.torch, "save", broken_save)
    newer = {**good, "iteration": good["iteration"] + 1}
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        save_checkpoint(newer, path)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["c.pt"]
    assert load_checkpoint(path)["iteration"] == good["iteration"]


def test_not_a_mappo_checkpoint(tmp_path):
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a spin-bench MAPPO checkpoint"):
        load_checkpoint(tmp_path / "other.pt")


def test_incomplete_payload_is_refused(good, tmp_path):
    bad = {k: v for k, v in good.items() if k != "optimizer"}
    with pytest.raises(CheckpointError, match="missing"):
        save_checkpoint(bad, tmp_path / "c.pt")
    assert not (tmp_path / "c.pt").exists()
