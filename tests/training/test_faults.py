"""Training with faults on: the trainer's config takes the fault levels (``--set attrition_rate=…``),
refuses a bad one with its name and range, and its batched env fails, stalls and terminates copies
as the plain batched world does."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

import spin_envs
from mappo_training.batched_env import BatchedSwarmEnv
from mappo_training.checkpoint import load_checkpoint
from mappo_training.config import TrainConfig


def test_the_config_carries_and_checks_the_fault_levels() -> None:
    cfg = TrainConfig(attrition_rate=0.3, obs_delay=2)
    assert cfg.faults == spin_envs.FaultConfig(attrition_rate=0.3, obs_delay=2)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    assert not TrainConfig().faults.active
    with pytest.raises(ValueError, match=r"^link_loss=1\.5 is invalid: expected a finite number in \[0, 1\]$"):
        TrainConfig(link_loss=1.5)
    with pytest.raises(ValueError, match=r"obs_delay=11 is invalid: expected an integer in \[0, max_cycles = 10\]"):
        TrainConfig(max_cycles=10, n_envs=2, minibatch_frames=10, obs_delay=11)


@pytest.mark.parametrize("scenario", ["tracking", "coverage", "multi_goal"])
def test_the_batched_env_with_every_fault_passes_the_spec_check(scenario: str) -> None:
    levels = {"attrition_rate": 0.5, "stuck_rate": 0.3, "byzantine_rate": 0.3, "obs_delay": 2, "link_loss": 0.3}
    env = BatchedSwarmEnv(scenario, n_envs=3, seed=7, max_cycles=12, **levels)
    assert env.world.faults == spin_envs.FaultConfig(**levels)
    check_env_specs(env)
    td = env.rollout(12, break_when_any_done=False)
    assert td["agents", "observation"].shape[:2] == (3, 12)


def test_a_copy_whose_agents_have_all_failed_is_terminated() -> None:
    env = BatchedSwarmEnv("tracking", n_envs=4, seed=3, n_agents=2, max_cycles=40, attrition_rate=1.0)
    td = env.reset()
    last = env.world.fault_state.failed_at.max(axis=1)
    first = int(last.min())
    for _ in range(first):
        td["agents", "action"] = torch.zeros(4, 2, 5)
        out = env.step(td)["next"]
        td = out
    np.testing.assert_array_equal(out["terminated"].numpy()[:, 0], last == first)
    np.testing.assert_array_equal(out["done"].numpy()[:, 0], last == first)


@pytest.mark.slow
def test_one_iteration_trains_under_attrition(tmp_path, capsys) -> None:
    from mappo_training.cli import main

    args = ["--scenario", "coverage", "--frames", "240", "--out", str(tmp_path / "run"), "--no-progress"]
    for item in ("n_envs=2", "minibatch_frames=120", "ppo_epochs=1", "eval_seeds=(100,)", "attrition_rate=0.3"):
        args += ["--set", item]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["iteration"] == 1
    saved = load_checkpoint(tmp_path / "run" / "checkpoint.pt")["config"]
    assert saved["attrition_rate"] == 0.3
