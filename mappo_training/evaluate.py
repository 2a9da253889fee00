"""Deterministic evaluation of a MAPPO actor on seeds never used for training.

Each evaluation seed ``s`` resets one env copy with ``reset_arrays(seed=s)`` and runs
``max_cycles`` (120) steps with the actor's mean action. The scores come from the
env's ground truth: the scenario's task metric (``task_metric()``) at the first and last
step and the Lloyd coverage cost (:func:`spin_envs.lloyd.lloyd_cost`, on the lattice the
leaderboard measures it on; beyond the paper, see docs/leaderboard.md). This is a
trainer-side check; the leaderboard's common evaluator scores the shipped policies through
:class:`mappo_training.policy.MappoPolicy`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

import spin_envs
from spin_envs.lloyd import LLOYD_LATTICE, lloyd_cost

__all__ = ["LLOYD_LATTICE", "lloyd_cost", "run_episodes"]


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
    from mappo_training.actor import deterministic_action

    def act(obs: NDArray[np.float32]) -> NDArray[np.float32]:
        with torch.no_grad():
            return deterministic_action(net, torch.as_tensor(obs)).numpy()

    was_training = net.training
    net.eval()
    try:
        return run_episodes(act, scenario, seeds, **overrides)
    finally:
        net.train(was_training)
