"""Stage-by-stage equivalence of APF and CBBA with the authors' prototype.

For every scenario and trial of ``tests/data/golden_prototype_n10.npz`` the recorded
states are turned into float32 observations exactly as the env builds them and fed,
in order from step 0, to a fresh policy; its actions must match the recorded ones.
The prototype itself, fed float32 observations, differs from its float64 recording by
up to 3.5e-4, hence the tolerance of 1e-3.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spin_envs import CoverageConfig, MultiGoalConfig, TrackingConfig, build_observations
from spin_policies import policy_class
from spin_policies.base import PolicyContext

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden_prototype_n10.npz"
CONFIGS = {"tracking": TrackingConfig(), "coverage": CoverageConfig(), "multi_goal": MultiGoalConfig()}
TOLERANCE = 1e-3


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(GOLDEN) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("trial", [0, 1, 2])
@pytest.mark.parametrize("scenario", list(CONFIGS))
@pytest.mark.parametrize("name", ["apf", "cbba"])
def test_actions_match_prototype(golden: dict[str, np.ndarray], name: str, scenario: str, trial: int) -> None:
    key = f"{scenario}_{name}_trial{trial}"
    positions, velocities = golden[f"{key}_positions"], golden[f"{key}_velocities"]
    targets, recorded = golden[f"{key}_targets"], golden[f"{key}_actions"]
    cfg = CONFIGS[scenario]
    n, m = positions.shape[1], targets.shape[1]
    context = PolicyContext(
        scenario, n, m, cfg.k_max, cfg.arena_size, cfg.sense_radius, tuple(f"agent_{i}" for i in range(n))
    )
    policy = policy_class(name)(context)
    policy.reset(0)
    errors = np.empty(len(recorded))
    for t in range(len(recorded)):
        obs = build_observations(positions[t], velocities[t], targets[t], cfg)
        assert obs.dtype == np.float32
        errors[t] = np.abs(policy.act_array(obs) - recorded[t]).max()
    worst = int(errors.argmax())
    assert errors.max() <= TOLERANCE, f"{key}: max error {errors.max():.2e} at step {worst}"
