"""Shared fixtures of the env tests: every registered id, with and without each stress wrapper."""

from __future__ import annotations

import os

import pytest

# Gymnasium's checker also opens a render_mode="human" env; keep SDL off any display.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import spin_envs  # noqa: E402

ENV_IDS = list(spin_envs.REGISTRY)

#: The stress variants every API test runs under: none, σ = 1 noise, 25% coordinate dropout.
STRESS = {"plain": {}, "noise": {"noise_sigma": 1.0}, "dropout": {"dropout_rate": 0.25}}


@pytest.fixture(params=ENV_IDS)
def env_id(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture(params=list(STRESS))
def stress(request: pytest.FixtureRequest) -> dict[str, float]:
    return STRESS[request.param]
