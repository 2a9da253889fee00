"""Deterministic evaluation of a MAPPO actor on seeds never used for training.

Each evaluation seed ``s`` resets one env copy with ``reset_arrays(seed=s)`` and runs
``max_cycles`` (120) steps with the actor's mean action. The scores come from the
env's ground truth: the scenario's task metric (``task_metric()``) at the first and last
step and the Lloyd coverage cost of :func:`lloyd_cost` (beyond the paper; see
docs/leaderboard.md). This is a trainer-side check; the leaderboard's common evaluator scores the shipped policies
through :class:`mappo_training.policy.MappoPolicy`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from scipy.spatial import cKDTree

import spin_envs
from spin_envs.scenarios.base import arena_lattice

#: Lattice points per axis for :func:`lloyd_cost` (the 32×32 lattice of the Voronoi metric).
LLOYD_LATTICE = 32


def lloyd_cost(positions: NDArray[np.floating], arena_size: float, lattice: int = LLOYD_LATTICE) -> float:
    """Lloyd coverage cost ``H``: mean over a ``lattice × lattice`` grid of arena points of the
    squared distance to the nearest agent.

    Args:
        positions: ``(N, 2)`` agent positions.
        arena_size: Arena side ``L``; the grid is ``linspace(0, L, lattice)`` per axis.
        lattice: Grid points per axis.
    """
    points = arena_lattice(arena_size, lattice)
    dist, _ = cKDTree(np.asarray(positions, dtype=np.float64)).query(points, k=1)
    return float(np.mean(dist**2))


def run_episodes(
    act: Callable[[NDArray[np.float32]], NDArray[np.floating]],
    scenario: str,
    seeds: tuple[int, ...],
    **overrides: Any,
) -> dict[str, Any]:
    """Run one episode per seed with the stacked-array policy ``act(obs (N, obs_dim)) → (N, 5)``.

    Returns:
        ``{"seeds", "initial", "final", "lloyd_initial", "lloyd_final", "return"}`` lists (one
        entry per seed) and their means / population stds (``final_mean``, ``final_std`` …).
    """
    rows: dict[str, list[float]] = {k: [] for k in ("initial", "final", "lloyd_initial", "lloyd_final", "return")}
    for seed in seeds:
        env = spin_envs.make(scenario, **overrides)
        obs = env.reset_arrays(seed=int(seed))
        size = env.config.arena_size
        rows["initial"].append(env.task_metric())
        rows["lloyd_initial"].append(lloyd_cost(env.positions, size))
        total, done = 0.0, False
        while not done:
            obs, reward, done = env.step_arrays(act(obs))
            total += reward
        rows["final"].append(env.task_metric())
        rows["lloyd_final"].append(lloyd_cost(env.positions, size))
        rows["return"].append(total)
    out: dict[str, Any] = {"seeds": [int(s) for s in seeds], **rows}
    for key, values in rows.items():
        out[f"{key}_mean"] = float(np.mean(values))
        out[f"{key}_std"] = float(np.std(values))
    return out


def evaluate_net(net: torch.nn.Module, scenario: str, seeds: tuple[int, ...], **overrides: Any) -> dict[str, Any]:
    """Evaluate an actor net (``obs → (loc, scale)``) with its mean action."""
    from mappo_training.networks import deterministic_action

    def act(obs: NDArray[np.float32]) -> NDArray[np.float32]:
        with torch.no_grad():
            return deterministic_action(net, torch.as_tensor(obs)).numpy()

    was_training = net.training
    net.eval()
    try:
        return run_episodes(act, scenario, seeds, **overrides)
    finally:
        net.train(was_training)
