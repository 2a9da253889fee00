"""Every field of every scenario config is validated (finite, in range, ordered), and absurd sizes are
refused before anything is allocated."""

from __future__ import annotations

import dataclasses
import math

import pytest

import spin_envs
from spin_envs.config import MAX_ENV_BYTES, CoverageConfig, MultiGoalConfig, TrackingConfig, WorldConfig

CONFIGS = (TrackingConfig, CoverageConfig, MultiGoalConfig)
ENV_IDS = {TrackingConfig: "tracking", CoverageConfig: "coverage", MultiGoalConfig: "multi_goal"}


def _float_fields(cls: type[WorldConfig]) -> list[str]:
    return [f.name for f in dataclasses.fields(cls) if f.type in ("float", float)]


@pytest.mark.parametrize("cls", CONFIGS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", True])
def test_every_float_field_refuses_non_finite_and_non_numbers(cls: type[WorldConfig], bad: object) -> None:
    names = _float_fields(cls)
    assert len(names) >= 10  # the world's and the scenario's own
    for name in names:
        with pytest.raises(ValueError, match=rf"^{name}=.* is invalid: expected"):
            cls(**{name: bad})


@pytest.mark.parametrize(
    ("cls", "changes", "name"),
    [
        (TrackingConfig, {"omega_x": math.nan}, "omega_x"),
        (TrackingConfig, {"accel_gain": math.inf}, "accel_gain"),
        (TrackingConfig, {"center_low": 70.0}, "center_low"),
        (TrackingConfig, {"amplitude_low": -1.0}, "amplitude_low"),
        (TrackingConfig, {"clip_low": 95.0}, "clip_low"),
        (TrackingConfig, {"clip_high": 120.0}, "clip_high"),
        (CoverageConfig, {"lloyd_lattice": 0}, "lloyd_lattice"),
        (CoverageConfig, {"lloyd_lattice": 1}, "lloyd_lattice"),
        (CoverageConfig, {"lloyd_lattice": 2.5}, "lloyd_lattice"),
        (CoverageConfig, {"lloyd_lattice": 10**6}, "lloyd_lattice"),
        (CoverageConfig, {"grid_low": 90.0}, "grid_low"),
        (CoverageConfig, {"jitter": 30.0}, "jitter"),
        (MultiGoalConfig, {"n_goals": True}, "n_goals"),
        (MultiGoalConfig, {"jitter": -1.0}, "jitter"),
        (WorldConfig, {"strict_actions": "yes"}, "strict_actions"),
        (WorldConfig, {"k_max": -1}, "k_max"),
        (WorldConfig, {"max_cycles": True}, "max_cycles"),
    ],
)
def test_a_bad_field_names_itself_and_what_is_allowed(cls: type[WorldConfig], changes: dict, name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name}=.* is invalid: expected "):
        cls(**changes)


def test_an_absurd_swarm_is_refused_before_any_allocation() -> None:
    # Without bodies the packing limit does not bind: the memory estimate does.
    with pytest.raises(ValueError, match=r"n_agents=10000000 is invalid: expected at most [\d,]+ agents.*GiB"):
        spin_envs.make("tracking", n_agents=10**7, body_radius=0.0)
    with pytest.raises(ValueError, match="n_agents=10000000"):
        spin_envs.make("coverage", n_agents=10**7, arena_size=1e6)
    big = WorldConfig(n_agents=100_000, body_radius=0.0)
    assert big.estimated_bytes() < MAX_ENV_BYTES


@pytest.mark.parametrize("cls", CONFIGS)
def test_the_defaults_and_the_env_ids_still_build(cls: type[WorldConfig]) -> None:
    env = spin_envs.make(ENV_IDS[cls])
    assert isinstance(env.unwrapped.config, cls)
    assert cls().estimated_bytes() < 10**6
