"""Shared fixtures of the env tests: every registered id, with and without each stress layer and fault."""

from __future__ import annotations

import os

import pytest

# Gymnasium's checker also opens a render_mode="human" env; keep SDL off any display.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import spin_envs  # noqa: E402

ENV_IDS = list(spin_envs.REGISTRY)

#: The stress variants every API test runs under: none, σ = 1 noise, 25% coordinate dropout,
#: each fault alone, and everything at once. The faults that strike at a random step run
#: 12-step episodes, so that the checkers' short rollouts see agents fail and stall; "all"
#: fails every agent within its episode (the copy terminates).
STRESS: dict[str, dict[str, float]] = {
    "plain": {},
    "noise": {"noise_sigma": 1.0},
    "dropout": {"dropout_rate": 0.25},
    "attrition": {"attrition_rate": 0.5, "max_cycles": 12},
    "stuck": {"stuck_rate": 0.5, "max_cycles": 12},
    "byzantine": {"byzantine_rate": 0.5},
    "delay": {"obs_delay": 3},
    "link_loss": {"link_loss": 0.3},
    "all": {
        "noise_sigma": 1.0,
        "dropout_rate": 0.25,
        "attrition_rate": 1.0,
        "stuck_rate": 0.5,
        "byzantine_rate": 0.5,
        "obs_delay": 2,
        "link_loss": 0.3,
        "max_cycles": 12,
    },
}


@pytest.fixture(params=ENV_IDS)
def env_id(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture(params=list(STRESS))
def stress(request: pytest.FixtureRequest) -> dict[str, float]:
    return STRESS[request.param]
