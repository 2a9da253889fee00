"""spin_envs: three PettingZoo parallel swarm scenarios (Tracking, Coverage, MultiGoal).

Importing the package registers ``spin/Tracking-v0``, ``spin/Coverage-v0`` and
``spin/MultiGoal-v0`` with PettingZoo (``pettingzoo.make("parallel", id)``) and, as
centralised single-agent views, with Gymnasium (``gymnasium.make(id)``).
"""

from __future__ import annotations

from spin_envs import wrappers
from spin_envs.config import CoverageConfig, MultiGoalConfig, TrackingConfig, WorldConfig
from spin_envs.core import ACTION_NAMES, build_observations, observation_layout
from spin_envs.env import SwarmEnv
from spin_envs.registry import REGISTRY, SCENARIO_IDS, make, make_centralized, pprint_registry, register_all, resolve_id
from spin_envs.scenarios.coverage import CoverageEnv
from spin_envs.scenarios.multigoal import MultiGoalEnv
from spin_envs.scenarios.tracking import TrackingEnv

register_all()

__version__ = "0.1.0"

__all__ = [
    "ACTION_NAMES",
    "REGISTRY",
    "SCENARIO_IDS",
    "CoverageConfig",
    "CoverageEnv",
    "MultiGoalConfig",
    "MultiGoalEnv",
    "SwarmEnv",
    "TrackingConfig",
    "TrackingEnv",
    "WorldConfig",
    "build_observations",
    "make",
    "make_centralized",
    "observation_layout",
    "pprint_registry",
    "resolve_id",
    "wrappers",
]
