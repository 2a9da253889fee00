"""A third-party policy for the leaderboard tests: it knows spin_envs only through observations.

``make_policy(env)`` heads every agent for its first target with a proportional action;
``make_bad_policy(env)`` returns actions outside ``Box(0, 1, (5,))``; ``make_broken_policy``
raises while it is being built.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class GreedyPolicy:
    """Move towards the first target entry of one's own observation; no behaviour distribution."""

    def __init__(self, agents: list[str], gain: float = 0.1) -> None:
        self.agents = agents
        self.gain = gain

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, observations: dict[str, Any]) -> dict[str, np.ndarray]:
        actions = {}
        for agent in self.agents:
            rel = np.asarray(observations[agent][4:6], dtype=np.float64)  # first target, relative
            u = np.clip(self.gain * rel, -1.0, 1.0)
            actions[agent] = np.array([0.0, max(-u[0], 0), max(u[0], 0), max(-u[1], 0), max(u[1], 0)], np.float32)
        return actions


class BadPolicy(GreedyPolicy):
    """Returns an action of 2.0, outside the action space."""

    def act(self, observations: dict[str, Any]) -> dict[str, np.ndarray]:
        return {a: np.full(5, 2.0, np.float32) for a in self.agents}


def make_policy(env: Any) -> GreedyPolicy:
    return GreedyPolicy(list(env.possible_agents))


def make_bad_policy(env: Any) -> BadPolicy:
    return BadPolicy(list(env.possible_agents))


def make_broken_policy(env: Any) -> GreedyPolicy:
    raise RuntimeError("this factory is broken on purpose")
