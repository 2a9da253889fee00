"""spin_envs: PettingZoo parallel swarm scenarios (Tracking, Coverage, MultiGoal) on one batched world.

Importing the package registers the built-in scenarios (``spin_envs.pprint_registry()``
lists them) with PettingZoo (``pettingzoo.make("parallel", id)``), with Gymnasium
as centralised single-agent views (``gymnasium.make(id)``) and as batched vector envs
(``gymnasium.make_vec(id, num_envs=E, vectorization_mode="vector_entry_point")``);
``spin_envs.register`` adds a scenario of your own.
"""

from __future__ import annotations

from spin_envs import wrappers
from spin_envs.config import CoverageConfig, FaultConfig, MultiGoalConfig, TrackingConfig, WorldConfig
from spin_envs.core import ACTION_NAMES, build_observations, observation_layout
from spin_envs.env import SwarmEnv
from spin_envs.registry import (
    REGISTRY,
    SCENARIO_IDS,
    default_config,
    deregister,
    get_scenario,
    make,
    make_centralized,
    pprint_registry,
    register,
    register_all,
    resolve_id,
    scenario_names,
)
from spin_envs.scenarios.base import MetricInfo, Scenario
from spin_envs.scenarios.coverage import CoverageEnv
from spin_envs.scenarios.multigoal import MultiGoalEnv
from spin_envs.scenarios.tracking import TrackingEnv
from spin_envs.vector import make_vec
from spin_envs.world import BatchedWorld

register_all()

__version__ = "0.1.0"

__all__ = [
    "ACTION_NAMES",
    "REGISTRY",
    "SCENARIO_IDS",
    "BatchedWorld",
    "CoverageConfig",
    "CoverageEnv",
    "FaultConfig",
    "MetricInfo",
    "MultiGoalConfig",
    "MultiGoalEnv",
    "Scenario",
    "SwarmEnv",
    "TrackingConfig",
    "TrackingEnv",
    "WorldConfig",
    "build_observations",
    "default_config",
    "deregister",
    "get_scenario",
    "make",
    "make_centralized",
    "make_vec",
    "observation_layout",
    "pprint_registry",
    "register",
    "resolve_id",
    "scenario_names",
    "wrappers",
]
