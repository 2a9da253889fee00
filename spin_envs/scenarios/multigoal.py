"""``spin/MultiGoal-v0``: the swarm splits over three goals."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from spin_envs.config import MultiGoalConfig
from spin_envs.env import SwarmEnv
from spin_envs.scenarios.base import (
    COMMON_DOC,
    FloatArray,
    MetricInfo,
    Scenario,
    Task,
    nearest_distances,
    nearest_points,
    survivor_mean,
)


def goal_counts(positions: FloatArray, goals: FloatArray) -> np.ndarray:
    """Head-count ``(E, M)`` of the agents whose nearest goal is each goal (ties to the lower goal index).

    Args:
        positions: ``(E, N, 2)``.
        goals: ``(E, M, 2)``.
    """
    return _counts(nearest_points(positions, goals)[1], goals.shape[1])


def _counts(owner: NDArray[np.int64], m: int, alive: NDArray[np.bool_] | None = None) -> NDArray[Any]:
    """Head-counts ``(E, M)`` from each agent's nearest goal ``owner`` ``(E, N)`` (of the ``alive`` agents only)."""
    e = owner.shape[0]
    weights = None if alive is None else alive.ravel().astype(np.float64)
    flat = (owner + m * np.arange(e)[:, None]).ravel()
    return np.bincount(flat, weights=weights, minlength=e * m).reshape(e, m)


class MultiGoal(Scenario[MultiGoalConfig]):
    """3 goals at the centres of 3 of the 4 cells of a 2×2 grid tiling ``[16, 84]²`` (33 and 67
    per axis), chosen at random and in random order, each jittered by ``U[−5, 5]²``.

    The primary metric is the mean distance of the agents to their nearest goal (lower is
    better). Shaped reward: ``−(D_t + 5·imbalance_t) / (10·s)``: ``D_t`` is that distance,
    ``imbalance_t`` the mean absolute deviation of the goal head-counts from ``N/M`` divided
    by ``N/M`` (so that a swarm that piles onto one goal is not rewarded), ``s = L/100``;
    shared by every agent.
    """

    name = "multi_goal"
    config_cls = MultiGoalConfig
    metric = MetricInfo(
        "mean_goal_distance",
        "Multi-Goal",
        "mean nearest-goal distance",
        "min",
        "arena units",
        column="Multi dist.",
        short="dist",
        of_distances=True,
    )
    target_kind = "goal"
    column_prefix = "multi"

    def n_targets(self, cfg: MultiGoalConfig) -> int:
        return cfg.n_goals

    def sample_task(self, rng: np.random.Generator, cfg: MultiGoalConfig) -> Task:
        s = cfg.scale
        # Cell centres (33 and 67 for the default grid), chosen in random order, as in
        # the prototype's recorded traces.
        axis = (cfg.grid_low + (np.arange(2) + 0.5) * (cfg.grid_high - cfg.grid_low) / 2) * s
        cells = np.array([[x, y] for y in axis for x in axis])
        chosen = rng.permutation(4)[: cfg.n_goals]
        jitter = rng.uniform(-cfg.jitter * s, cfg.jitter * s, size=(cfg.n_goals, 2))
        return {"targets": cells[chosen] + jitter}

    def task_metric(self, positions: FloatArray, targets: FloatArray, cfg: MultiGoalConfig) -> FloatArray:
        result: FloatArray = nearest_distances(positions, targets).mean(axis=-1)
        return result

    def reward(self, positions: FloatArray, targets: FloatArray, cfg: MultiGoalConfig) -> FloatArray:
        dist, owner = nearest_points(positions, targets)  # one pass for the distance and the head-counts
        fair = positions.shape[1] / targets.shape[1]
        imbalance = np.abs(_counts(owner, targets.shape[1]) - fair).mean(axis=1) / fair
        result: FloatArray = -(dist.mean(axis=-1) + 5.0 * imbalance) / (10.0 * cfg.scale)
        return result

    # Under attrition: one masked pass over every copy instead of one call per survivor count.
    def survivor_metric(
        self, positions: FloatArray, targets: FloatArray, alive: NDArray[np.bool_], cfg: MultiGoalConfig
    ) -> FloatArray:
        if alive.all():
            return self.task_metric(positions, targets, cfg)
        return survivor_mean(nearest_distances(positions, targets), alive)

    def survivor_reward(
        self, positions: FloatArray, targets: FloatArray, alive: NDArray[np.bool_], cfg: MultiGoalConfig
    ) -> FloatArray:
        if alive.all():
            return self.reward(positions, targets, cfg)
        dist, owner = nearest_points(positions, targets)
        survivors = alive.sum(axis=1)
        fair = np.maximum(survivors, 1)[:, None] / targets.shape[1]
        imbalance = np.abs(_counts(owner, targets.shape[1], alive) - fair).mean(axis=1) / fair[:, 0]
        result: FloatArray = -(survivor_mean(dist, alive, empty=0.0) + 5.0 * imbalance) / (10.0 * cfg.scale)
        result[survivors == 0] = 0.0
        return result


class MultiGoalEnv(SwarmEnv):
    __doc__ = "    # MultiGoal (`spin/MultiGoal-v0`)\n\n    " + (MultiGoal.__doc__ or "") + COMMON_DOC
    scenario = MultiGoal()
    metadata = {**SwarmEnv.metadata, "name": "spin_multigoal_v0"}


def parallel_env(**kwargs: Any) -> MultiGoalEnv:
    """Create the parallel env (PettingZoo convention)."""
    return MultiGoalEnv(**kwargs)
