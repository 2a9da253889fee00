"""Short training runs, resume after an interruption, the CLI and the evaluation helpers."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch

from mappo_training.checkpoint import CheckpointError, load_checkpoint
from mappo_training.config import EVAL_SEEDS, TrainConfig
from mappo_training.evaluate import LLOYD_LATTICE, lloyd_cost
from mappo_training.trainer import train

from .conftest import tiny_config


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
@pytest.mark.parametrize("scenario,credit", [("coverage", True), ("multi_goal", True), ("coverage", False)])
def test_short_run_has_finite_losses(scenario, credit, tmp_path):
    cfg = tiny_config(scenario, iterations=2, n_envs=8, minibatch_frames=480, agent_credit=credit)  # 1920 frames
    summary = train(cfg, tmp_path, progress=False)
    assert summary["frames"] == 1920 and summary["iteration"] == 2
    rows = _rows(tmp_path / "train_log.csv")
    assert len(rows) == 2
    for row in rows:
        for key in ("loss_objective", "loss_critic", "loss_entropy", "episode_return"):
            assert np.isfinite(float(row[key])), (key, row)
    ev = _rows(tmp_path / "eval_log.csv")
    assert len(ev) == 1 and np.isfinite(float(ev[0]["final_mean"]))
    assert json.loads((tmp_path / "summary.json").read_text())["eval"]["seeds"] == [100]


def test_tracking_run_writes_checkpoint_and_logs(trained_run):
    out, summary = trained_run
    payload = load_checkpoint(out / "checkpoint.pt")
    assert payload["iteration"] == 2 and payload["scenario"] == "tracking" and payload["n_agents"] == 10
    for row in _rows(out / "train_log.csv"):
        assert np.isfinite(float(row["loss_objective"])) and np.isfinite(float(row["loss_critic"]))
    assert summary["eval"]["final_mean"] > 0


def _adam_steps(payload):
    return {int(s["step"]) for s in payload["optimizer"]["state"].values()}


@pytest.mark.slow
def test_resume_continues_from_saved_iteration_and_optimiser(tmp_path):
    cfg = tiny_config("tracking", iterations=4, checkpoint_every=2)
    interrupted = train(cfg, tmp_path / "a", progress=False, stop_after_iterations=3)
    assert interrupted["iteration"] == 3
    saved = load_checkpoint(tmp_path / "a" / "checkpoint.pt")
    assert saved["iteration"] == 2  # iteration 3 was lost with the "crash"
    steps_per_iteration = _adam_steps(saved).pop() // 2
    resumed = train(cfg, tmp_path / "a", resume=True, progress=False)
    assert resumed["start_iteration"] == 2 and resumed["iteration"] == 4
    final = load_checkpoint(tmp_path / "a" / "checkpoint.pt")
    assert _adam_steps(final) == {4 * steps_per_iteration}  # a fresh optimiser would count 2 iterations
    assert [int(r["iteration"]) for r in _rows(tmp_path / "a" / "train_log.csv")] == [1, 2, 3, 4]

    # The resumed run is the run that was never interrupted.
    train(cfg, tmp_path / "b", progress=False)
    straight = load_checkpoint(tmp_path / "b" / "checkpoint.pt")
    for key, value in straight["actor"].items():
        torch.testing.assert_close(final["actor"][key], value, rtol=0, atol=0)


def test_resume_refuses_other_scenario_and_missing_checkpoint(trained_run, tmp_path):
    out, _ = trained_run
    with pytest.raises(CheckpointError, match="tracking run"):
        train(tiny_config("coverage"), out, resume=True, progress=False)
    with pytest.raises(CheckpointError, match="does not exist"):
        train(tiny_config("tracking"), tmp_path, resume=True, progress=False)


@pytest.mark.slow
def test_cli_runs_and_exports(tmp_path, capsys):
    from mappo_training.cli import main

    export = tmp_path / "policy.pt"
    args = [
        "--scenario",
        "tracking",
        "--frames",
        "240",
        "--out",
        str(tmp_path / "run"),
        "--no-progress",
        "--export",
        str(export),
        "--set",
        "n_envs=2",
        "--set",
        "minibatch_frames=120",
        "--set",
        "ppo_epochs=1",
        "--set",
        "eval_seeds=(100,)",
    ]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["iteration"] == 1
    assert load_checkpoint(export)["kind"] == "policy"
    assert main(["--scenario", "tracking", "--out", str(tmp_path), "--set", "lr=-1"]) == 2
    with pytest.raises(SystemExit):
        main(["--scenario", "tracking", "--out", str(tmp_path), "--set", "no_such_field=1"])


def test_config_validation_and_seed_separation():
    cfg = TrainConfig()
    assert cfg.eval_seeds == EVAL_SEEDS == (100, 101, 102, 103, 104)
    assert cfg.train_seed_base >= 10**6 > max(cfg.eval_seeds)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="scenario"):
        TrainConfig(scenario="spread")
    with pytest.raises(ValueError, match="eval_seeds"):
        TrainConfig(eval_seeds=(10**6,))
    with pytest.raises(ValueError, match="minibatch_frames"):
        TrainConfig(n_envs=1, minibatch_frames=500)


def test_lloyd_cost_matches_a_naive_loop():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 100, size=(7, 2))
    axis = np.linspace(0, 100, LLOYD_LATTICE)
    naive = np.mean([min((x - p[0]) ** 2 + (y - p[1]) ** 2 for p in pos) for x in axis for y in axis])
    assert lloyd_cost(pos, 100.0) == pytest.approx(naive, rel=1e-12)


@pytest.mark.slow
def test_team_reward_run_with_one_team_value(tmp_path):
    cfg = tiny_config("tracking", iterations=1, agent_credit=False)
    summary = train(cfg, tmp_path, progress=False)
    payload = load_checkpoint(tmp_path / "checkpoint.pt")
    assert payload["config"]["agent_credit"] is False and np.isfinite(summary["eval"]["final_mean"])
    row = _rows(tmp_path / "train_log.csv")[0]
    assert np.isfinite(float(row["loss_critic"]))


def test_zero_init_mean_starts_at_zero_acceleration(tmp_path):
    from mappo_training.networks import deterministic_action
    from mappo_training.trainer import Trainer

    trainer = Trainer(tiny_config("coverage", zero_init_mean=True), tmp_path)
    obs = torch.randn(4, 10, trainer.env_info["obs_dim"]) * 30
    torch.testing.assert_close(deterministic_action(trainer.actor_net, obs), torch.full((4, 10, 5), 0.5))
