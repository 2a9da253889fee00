"""Episodes under attrition: the observations handed to a policy, and the task metric over the survivors.

A failed agent leaves ``env.agents`` and its observation leaves the dict (PettingZoo's
convention); the evaluator hands every policy the whole swarm's observations all the same,
the failed agents' rows all zeros (the batched world's convention), and sends their actions,
which the env ignores: a policy is never told who has failed, as a real swarm is not.

The episode's task metric (``initial``, ``final``, the ``task`` trace) is the scenario's
metric over the agents alive at each state (``scenario.survivor_metric``). Once every agent
has failed the episode ends; its remaining states repeat the last one (nobody moves), and its
task metric holds the value it had when the last agent fell, so that every record stays
finite. The record adds ``lost_fraction`` (the fraction of the swarm failed by the end) and
``wiped_out`` (whether every agent failed). Every other metric (distances, cliques, safety)
reads every body, failed ones included: they stay in the arena as obstacles.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from leaderboard.evaluation.scenarios import resolve
from spin_envs.config import WorldConfig

__all__ = ["fault_fields", "hold_still", "survivor_series", "whole_swarm"]


def whole_swarm(
    obs: Mapping[str, NDArray[np.float32]], agents: Sequence[str], obs_dim: int
) -> dict[str, NDArray[np.float32]]:
    """``obs`` with an all-zero row for every agent of ``agents`` it lacks (the failed ones)."""
    if len(obs) == len(agents):
        return dict(obs)
    zero = np.zeros(obs_dim, np.float32)
    return {a: obs[a] if a in obs else zero.copy() for a in agents}


def hold_still(
    positions: list[NDArray[np.float64]],
    targets: list[NDArray[np.float64]],
    alive: list[NDArray[np.bool_]],
    horizon: int,
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]], list[NDArray[np.bool_]]]:
    """An episode's states padded to ``horizon + 1`` with its last one (every agent has failed: nothing moves)."""
    rest = horizon + 1 - len(positions)
    return positions + [positions[-1]] * rest, targets + [targets[-1]] * rest, alive + [alive[-1]] * rest


def survivor_series(
    scenario: str,
    positions: NDArray[np.float64],
    targets: NDArray[np.float64],
    alive: NDArray[np.bool_],
    config: WorldConfig,
) -> NDArray[np.float64]:
    """The task metric ``(T + 1,)`` of each state over its surviving agents.

    Args:
        scenario: A registered scenario name or id.
        positions: ``(T + 1, N, 2)`` true positions.
        targets: ``(T + 1, M, 2)`` true targets.
        alive: ``(T + 1, N)`` True for the agents alive at each state.
        config: The env's config.

    Returns:
        The metric over the survivors; a state with none holds the last value with some.
    """
    task = resolve(scenario)
    series = np.asarray(task.survivor_metric(positions, targets, alive, config), dtype=np.float64)
    empty = ~alive.any(axis=1)
    if empty.any():
        last = int(np.flatnonzero(~empty).max()) if (~empty).any() else 0
        series[empty] = series[last]
    return series


def fault_fields(alive: NDArray[np.bool_]) -> dict[str, Any]:
    """``lost_fraction`` and ``wiped_out`` of an episode from its ``(T + 1, N)`` alive masks."""
    return {"lost_fraction": float(np.logical_not(alive[-1]).mean()), "wiped_out": bool(not alive[-1].any())}
