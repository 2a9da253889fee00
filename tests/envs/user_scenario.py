"""A scenario written outside the package, in one file, as docs/envs.md shows.

``Ring``: four goals evenly spaced on a circle that turns slowly about the arena centre;
the swarm should spread over them. Importing this module registers ``user/Ring-v0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import spin_envs
from spin_envs.config import WorldConfig
from spin_envs.scenarios.base import MetricInfo, Scenario, nearest_distances


@dataclass(frozen=True)
class RingConfig(WorldConfig):
    """Ring: goals on a circle of radius ``ring_radius`` (for L = 100), turning by ``turn_rate`` rad per step.

    Attributes:
        ring_radius: Radius of the circle.
        turn_rate: Angular speed of the goals.
        n_goals: Number of goals on the circle.
    """

    ring_radius: float = 30.0
    turn_rate: float = 0.01
    n_goals: int = 4

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.ring_radius < 50:
            raise ValueError(f"ring_radius={self.ring_radius!r} is invalid: expected a number in (0, 50)")


class Ring(Scenario):
    """Goals on a slowly turning circle; metric: mean distance to the nearest goal (lower is better)."""

    name = "ring"
    config_cls = RingConfig
    metric = MetricInfo("mean_goal_distance", "Ring", "mean nearest-goal distance", "min", "arena units")
    target_kind = "goal"

    def n_targets(self, cfg: RingConfig) -> int:
        return cfg.n_goals

    def sample_task(self, rng: np.random.Generator, cfg: RingConfig) -> dict:
        return {"phase": np.float64(rng.uniform(0.0, 2.0 * np.pi))}

    def targets_at(self, task: dict, t: np.ndarray, cfg: RingConfig) -> np.ndarray:
        angle = (
            task["phase"][..., None]
            + cfg.turn_rate * np.asarray(t)[..., None]
            + np.arange(cfg.n_goals) * (2.0 * np.pi / cfg.n_goals)
        )
        centre, radius = cfg.arena_size / 2.0, cfg.ring_radius * cfg.scale
        return np.stack([centre + radius * np.cos(angle), centre + radius * np.sin(angle)], axis=-1)

    def task_from_targets(self, targets: np.ndarray, task: dict, cfg: RingConfig) -> dict:
        first = np.asarray(targets)[0] - cfg.arena_size / 2.0
        return {"phase": np.float64(np.arctan2(first[1], first[0]))}

    def task_metric(self, positions: np.ndarray, targets: np.ndarray, cfg: RingConfig) -> np.ndarray:
        return nearest_distances(positions, targets).mean(axis=-1)

    def reward(self, positions: np.ndarray, targets: np.ndarray, cfg: RingConfig) -> np.ndarray:
        return -self.task_metric(positions, targets, cfg) / (10.0 * cfg.scale)


if "user/Ring-v0" not in spin_envs.REGISTRY:
    spin_envs.register("user/Ring-v0", Ring(), max_cycles=60)
