"""A uniform random policy: the floor every controller should beat."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spin_envs.config import is_int, require
from spin_policies.base import BasePolicy, FloatArray, JointView, PolicyContext


@dataclass(frozen=True)
class RandomConfig:
    """Random policy configuration.

    Attributes:
        seed: Seed of the policy's generator at construction; ``reset(seed)`` reseeds it.
            ``None`` draws fresh entropy.
    """

    seed: int | None = None

    def __post_init__(self) -> None:
        ok = self.seed is None or (is_int(self.seed) and self.seed >= 0)
        require(ok, "RandomConfig.seed", self.seed, "None or an integer >= 0")


class RandomPolicy(BasePolicy):
    """Actions drawn uniformly from ``[0, 1]⁵`` per agent, from the policy's own generator.

    ``reset(seed)`` reseeds the generator (``reset()`` without a seed keeps it running);
    the global NumPy RNG is never used. Its behaviour distribution is the action
    normalised to sum 1, reordered to ``[N, S, E, W, pin]`` (the leaderboard's rule for
    policies without one, docs/leaderboard.md).

    Args:
        context: What the policy knows of the env.
        config: A :class:`RandomConfig`; ``None`` takes the defaults.
    """

    config_cls = RandomConfig

    def __init__(self, context: PolicyContext, config: RandomConfig | None = None) -> None:
        super().__init__(context, config)
        self._rng = np.random.default_rng(self.config.seed)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def _act(self, view: JointView) -> tuple[FloatArray, FloatArray]:
        actions = self._rng.random((self.context.n_agents, 5))
        # Env order [hold, left, right, down, up] -> behaviour order [N, S, E, W, pin].
        p = actions[:, [4, 3, 2, 1, 0]]
        return actions, p / np.maximum(p.sum(axis=1, keepdims=True), 1e-12)
