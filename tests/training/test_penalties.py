"""The safety penalties in training: config guards, the env the trainer builds, and per-agent credit."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from mappo_training.batched_env import BatchedSwarmEnv
from mappo_training.cli import _parse_set
from mappo_training.config import TrainConfig
from mappo_training.trainer import Trainer
from spin_envs.contacts import body_contacts

from .conftest import tiny_config

CROWD = {"n_agents": 12, "arena_size": 40.0, "exclusion_sweeps": 0}  # no exclusion: bodies do overlap


@pytest.mark.parametrize("name", ["overlap_penalty", "wall_penalty", "penalty_clearance"])
@pytest.mark.parametrize("bad", [-0.5, math.nan, math.inf, "0.5"])
def test_a_negative_or_non_finite_weight_is_refused_with_its_name(name: str, bad: object) -> None:
    message = f"{name}={bad!r} is invalid: expected a finite number >= 0"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        TrainConfig(**{name: bad})


def test_the_weights_are_set_like_any_field_and_reach_the_training_env(tmp_path: Path) -> None:
    overrides = _parse_set(["overlap_penalty=0.5", "wall_penalty=0.25", "penalty_clearance=0.125"])
    assert overrides == {"overlap_penalty": 0.5, "wall_penalty": 0.25, "penalty_clearance": 0.125}
    assert TrainConfig().penalties == {"overlap_penalty": 0.0, "wall_penalty": 0.0, "penalty_clearance": 0.0}
    trainer = Trainer(tiny_config(**overrides), tmp_path / "run")
    config = trainer.env.config
    assert (config.overlap_penalty, config.wall_penalty, config.penalty_clearance) == (0.5, 0.25, 0.125)
    assert trainer.state_payload()["config"]["overlap_penalty"] == 0.5


def _rewards(scenario: str, credit: bool, **penalties: float) -> tuple[BatchedSwarmEnv, list[torch.Tensor]]:
    env = BatchedSwarmEnv(scenario, n_envs=3, seed=21, agent_credit=credit, **CROWD, **penalties)
    td = env.reset()
    actions = torch.rand(6, 3, env.n_agents, 5, generator=torch.Generator().manual_seed(0))
    out = []
    for t in range(6):
        td["agents", "action"] = actions[t]
        td = env.step(td)["next"]
        out.append(td["agents", "reward"][..., 0].clone())
    return env, out


@pytest.mark.parametrize("scenario", ["tracking", "coverage", "multi_goal"])
def test_each_agent_pays_its_own_penalty_and_the_team_the_mean(scenario: str) -> None:
    weights = {"overlap_penalty": 0.25, "wall_penalty": 0.5}
    _, plain_credit = _rewards(scenario, True)
    env, credit = _rewards(scenario, True, **weights)
    _, team = _rewards(scenario, False, **weights)
    overlaps, walls = body_contacts(env.world.positions, env.config.body_radius, env.config.arena_size)
    penalties = 0.25 * overlaps + 0.5 * walls
    assert overlaps.sum() > 0 and walls.sum() > 0
    expected = plain_credit[-1].double().numpy() - penalties
    np.testing.assert_allclose(credit[-1].double().numpy(), expected, rtol=0, atol=1e-6)
    if scenario != "coverage":  # Coverage's difference reward does not split the team reward
        torch.testing.assert_close(credit[-1].mean(-1), team[-1][:, 0], atol=1e-5, rtol=0)


def test_agent_credit_needs_the_shaped_reward() -> None:
    message = "agent_credit=True needs reward_mode='shaped' (the shares split the shaped team reward)"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        BatchedSwarmEnv("tracking", n_envs=1, agent_credit=True, reward_mode="zero")
    assert BatchedSwarmEnv("tracking", n_envs=1, agent_credit=True, reward_mode="shaped").agent_credit
