"""Third-party policies for the swarm-preset tests: one that needs an N × N-sized buffer, one that cannot be built.

``make_hungry(env)`` asks for ``40,000²`` doubles (12.8 GB) while it is built, untouched
(``np.empty``), so that only an address-space limit makes it fail; ``make_broken(env)`` raises.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class Hold:
    """Every agent holds still."""

    def __init__(self, agents: list[str]) -> None:
        self.agents = agents

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, observations: dict[str, Any]) -> dict[str, np.ndarray]:
        return {a: np.array([1.0, 0.0, 0.0, 0.0, 0.0], np.float32) for a in self.agents}


def make_hungry(env: Any) -> Hold:
    buffer = np.empty((40_000, 40_000))
    del buffer
    return Hold(list(env.possible_agents))


def make_broken(env: Any) -> Hold:
    raise RuntimeError("this factory is broken on purpose")
