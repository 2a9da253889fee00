"""Policy-only snapshots along a run (``TrainConfig.snapshots``, ``spin-mappo-train --snapshots``) and the
exported policy's validated swarm sizes (``--validated-n``)."""

from __future__ import annotations

import pytest
import torch

from mappo_training.checkpoint import load_checkpoint
from mappo_training.cli import main
from mappo_training.config import TrainConfig
from mappo_training.policy import MappoPolicy
from mappo_training.trainer import train

from .conftest import tiny_config


@pytest.mark.parametrize(
    "iterations,snapshots,expected",
    [(10, 0, ()), (10, 4, (3, 5, 8, 10)), (10, 1, (10,)), (3, 5, (1, 2, 3)), (7, 2, (4, 7))],
)
def test_snapshot_iterations_are_closest_to_each_fraction(iterations, snapshots, expected):
    cfg = tiny_config(iterations=iterations, snapshots=snapshots)
    assert cfg.snapshot_iterations == expected


def test_snapshots_must_be_a_count():
    with pytest.raises(ValueError, match=r"snapshots=-1 is invalid: expected an integer >= 0"):
        TrainConfig(snapshots=-1)


@pytest.mark.slow
def test_run_writes_policy_snapshots_with_their_frames(tmp_path):
    cfg = tiny_config(iterations=4, snapshots=2, checkpoint_every=4)
    train(cfg, tmp_path, progress=False)
    files = sorted(p.name for p in (tmp_path / "snapshots").iterdir())
    per = cfg.frames_per_batch
    assert files == [f"frames_{2 * per:09d}.pt", f"frames_{4 * per:09d}.pt"]  # no temporary files left behind
    first = load_checkpoint(tmp_path / "snapshots" / files[0])
    last = load_checkpoint(tmp_path / "snapshots" / files[1])
    assert first["kind"] == last["kind"] == "policy"
    assert (first["frames"], first["iteration"]) == (2 * per, 2) and last["frames"] == 4 * per
    # The last snapshot is the final actor; the first is the actor of half-way, which training changed since.
    final = load_checkpoint(tmp_path / "checkpoint.pt")["actor"]
    assert all(torch.equal(last["actor"][k], final[k]) for k in final)
    assert any(not torch.equal(first["actor"][k], final[k]) for k in final)
    policy = MappoPolicy(first)
    assert policy.trained_frames == 2 * per


@pytest.mark.slow
def test_cli_snapshots_flag(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        ["--scenario", "tracking", "--frames", "480", "--out", str(out), "--snapshots", "2", "--no-progress"]
        + [f"--set={k}={v}" for k, v in dict(n_envs=2, minibatch_frames=120, actor_cells=16, critic_cells=16).items()]
    )
    assert code == 0, capsys.readouterr().err
    assert sorted(p.name for p in (out / "snapshots").iterdir()) == ["frames_000000240.pt", "frames_000000480.pt"]
    assert load_checkpoint(out / "checkpoint.pt")["config"]["snapshots"] == 2
    # Exporting the finished run records the swarm sizes its policy was validated on.
    export = tmp_path / "policy.pt"
    resume = ["--scenario", "tracking", "--out", str(out), "--resume", "--no-progress", "--export", str(export)]
    assert main([*resume, "--validated-n", "10:40"]) == 0
    assert load_checkpoint(export)["validated_n"] == [10, 40]
    with pytest.raises(SystemExit):
        main([*resume, "--validated-n", "40:10"])
    assert "--validated-n '40:10' is invalid: expected LOW:HIGH" in capsys.readouterr().err
