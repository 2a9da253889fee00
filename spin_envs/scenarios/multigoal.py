"""``spin/MultiGoal-v0``: the swarm splits over three goals."""

from __future__ import annotations

from typing import Any

import numpy as np

from spin_envs.config import MultiGoalConfig
from spin_envs.env import SwarmEnv
from spin_envs.scenarios.base import COMMON_DOC, FloatArray, Scenario, nearest_distances


class MultiGoal(Scenario):
    """3 goals at the centres of 3 of the 4 cells of a 2×2 grid tiling ``[16, 84]²`` (33 and 67
    per axis), chosen at random and in random order, each jittered by ``U[−5, 5]²``.

    Shaped reward: ``−(D_t + 5·imbalance_t) / (10·s)``: ``D_t`` is the mean distance of
    the agents to their nearest goal, ``imbalance_t`` the mean absolute deviation of
    the goal head-counts from ``N/M`` divided by ``N/M`` (so that a swarm that piles
    onto one goal is not rewarded), ``s = L/100``; shared by every agent.
    """

    name = "multi_goal"
    config_cls = MultiGoalConfig

    def n_targets(self, cfg: MultiGoalConfig) -> int:
        return cfg.n_goals

    def sample_task(self, rng: np.random.Generator, cfg: MultiGoalConfig) -> dict[str, Any]:
        s = cfg.scale
        # Cell centres (33 and 67 for the default grid), chosen in random order, as in
        # the prototype's recorded traces.
        axis = (cfg.grid_low + (np.arange(2) + 0.5) * (cfg.grid_high - cfg.grid_low) / 2) * s
        cells = np.array([[x, y] for y in axis for x in axis])
        chosen = rng.permutation(4)[: cfg.n_goals]
        jitter = rng.uniform(-cfg.jitter * s, cfg.jitter * s, size=(cfg.n_goals, 2))
        return {"targets": cells[chosen] + jitter}

    def task_metric(self, positions: FloatArray, targets: FloatArray, cfg: MultiGoalConfig) -> float:
        return float(nearest_distances(positions, targets).mean())

    def reward(self, positions: FloatArray, targets: FloatArray, cfg: MultiGoalConfig) -> float:
        diff = positions[:, None, :] - targets[None, :, :]
        nearest = np.einsum("nmk,nmk->nm", diff, diff).argmin(axis=1)
        counts = np.bincount(nearest, minlength=len(targets))
        fair = len(positions) / len(targets)
        imbalance = np.abs(counts - fair).mean() / fair
        return -(self.task_metric(positions, targets, cfg) + 5.0 * imbalance) / (10.0 * cfg.scale)


class MultiGoalEnv(SwarmEnv):
    __doc__ = "    # MultiGoal (`spin/MultiGoal-v0`)\n\n    " + (MultiGoal.__doc__ or "") + COMMON_DOC
    scenario = MultiGoal()
    metadata = {**SwarmEnv.metadata, "name": "spin_multigoal_v0"}


def parallel_env(**kwargs):
    """Create the parallel env (PettingZoo convention)."""
    return MultiGoalEnv(**kwargs)
