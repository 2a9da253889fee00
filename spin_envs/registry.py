"""The one registry: every id maps to its env class; PettingZoo and Gymnasium ids come from it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium
import pettingzoo

from spin_envs.env import SwarmEnv
from spin_envs.scenarios.coverage import CoverageEnv
from spin_envs.scenarios.multigoal import MultiGoalEnv
from spin_envs.scenarios.tracking import TrackingEnv


@dataclass(frozen=True)
class EnvEntry:
    """One registered scenario.

    Attributes:
        env_cls: The parallel env class.
        summary: One line for :func:`pprint_registry`.
    """

    env_cls: type[SwarmEnv]
    summary: str


REGISTRY: dict[str, EnvEntry] = {
    "spin/Tracking-v0": EnvEntry(
        TrackingEnv, "follow one target on an oscillatory path; metric: mean distance (lower is better)"
    ),
    "spin/Coverage-v0": EnvEntry(
        CoverageEnv, "disperse over the arena (the paper's Dispersion); metric: spatial entropy (higher is better)"
    ),
    "spin/MultiGoal-v0": EnvEntry(
        MultiGoalEnv, "split over 3 goals; metric: mean distance to the nearest goal (lower is better)"
    ),
}

#: Short scenario names (as used by policies and the leaderboard) to ids.
SCENARIO_IDS: dict[str, str] = {entry.env_cls.scenario.name: env_id for env_id, entry in REGISTRY.items()}


def resolve_id(env_id: str) -> str:
    """Accept a registered id or a short scenario name (``"tracking"``); return the id."""
    if env_id in REGISTRY:
        return env_id
    if env_id in SCENARIO_IDS:
        return SCENARIO_IDS[env_id]
    raise ValueError(f"unknown env id {env_id!r}: expected one of {sorted(REGISTRY)} or {sorted(SCENARIO_IDS)}")


def make(
    env_id: str,
    *,
    noise_sigma: float = 0.0,
    dropout_rate: float = 0.0,
    render_mode: str | None = None,
    **overrides: Any,
) -> Any:
    """Create a parallel env by id.

    Args:
        env_id: A registered id (see :func:`pprint_registry`) or a short scenario name.
        noise_sigma: If > 0, wrap in :class:`~spin_envs.wrappers.GaussianObservationNoise`.
        dropout_rate: If > 0, wrap in :class:`~spin_envs.wrappers.CoordinateDropout`
            (applied after the noise).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        **overrides: Fields of the scenario's config dataclass; a misspelled one is an error.

    Returns:
        A ``pettingzoo.ParallelEnv``.
    """
    from spin_envs.wrappers import CoordinateDropout, GaussianObservationNoise

    env: Any = REGISTRY[resolve_id(env_id)].env_cls(render_mode=render_mode, **overrides)
    if noise_sigma < 0 or dropout_rate < 0:
        raise ValueError(f"noise_sigma={noise_sigma!r} and dropout_rate={dropout_rate!r} must be >= 0")
    if noise_sigma > 0:
        env = GaussianObservationNoise(env, noise_sigma)
    if dropout_rate > 0:
        env = CoordinateDropout(env, dropout_rate)
    return env


def make_centralized(env_id: str, **kwargs: Any) -> Any:
    """Gymnasium entry point: a :class:`~spin_envs.gym_view.CentralizedSwarmEnv` over :func:`make`."""
    from spin_envs.gym_view import CentralizedSwarmEnv

    return CentralizedSwarmEnv(make(env_id, **kwargs))


def pprint_registry() -> None:
    """Print the registered ids with their one-line summaries and default configs."""
    for env_id, entry in REGISTRY.items():
        cfg = entry.env_cls.scenario.config_cls()
        print(f"{env_id:<20} {entry.summary}")
        print(f"{'':<20} n_agents={cfg.n_agents} arena_size={cfg.arena_size} max_cycles={cfg.max_cycles}")


def register_all() -> None:
    """Register every id with PettingZoo's parallel registry and with Gymnasium."""
    for env_id in REGISTRY:
        if env_id not in pettingzoo.parallel_registry:
            pettingzoo.register(
                "parallel", env_id, entry_point="spin_envs.registry:_parallel_entry", kwargs={"env_id": env_id}
            )
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="spin_envs.registry:make_centralized", kwargs={"env_id": env_id})


def _parallel_entry(env_id: str, **kwargs: Any) -> Any:
    return make(env_id, **kwargs)
