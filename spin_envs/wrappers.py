"""Stress wrappers: they degrade what every controller sees, never the true state.

Both wrappers act on the *coordinate entries* of each observation: own position,
own velocity, the relative target positions and the relative positions of the
peer slots that hold a peer. Padding of empty peer slots and the peer mask are left
alone. Spaces and the agent set are unchanged; noisy values are clipped into the
observation space (whose coordinate bounds are ``±2L``, so this binds only for
noise far beyond the paper's σ ≤ 4). Each wrapper draws from its own generator,
seeded from the seed passed to ``reset`` (with a wrapper-specific spawn key), so
a seeded run is reproducible and the env's own generator is not consumed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from pettingzoo.utils.wrappers import BaseParallelWrapper

from spin_envs.env import SwarmEnv


class _ObservationStress(BaseParallelWrapper):
    """Common machinery: seeding, the coordinate mask and the per-step transform."""

    _spawn_key: int = 0

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, SwarmEnv):
            raise TypeError(f"{type(self).__name__} wraps spin_envs environments, got {type(base).__name__}")
        self._base: SwarmEnv = base
        self._rng: np.random.Generator | None = None
        layout = base.layout
        self._peer_slice = layout["peers"]
        self._mask_slice = layout["peer_mask"]

    @property
    def max_cycles(self) -> int:
        return self._base.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        self._base.max_cycles = value

    def state(self) -> NDArray[np.float32]:
        return self.env.state()

    def _coordinate_mask(self, obs: NDArray[np.float32]) -> NDArray[np.bool_]:
        """``(N, obs_dim)`` True on the entries this wrapper may alter."""
        mask = np.ones(obs.shape, dtype=bool)
        mask[:, self._mask_slice] = False
        mask[:, self._peer_slice] = np.repeat(obs[:, self._mask_slice] > 0.5, 2, axis=1)
        return mask

    def _transform(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        raise NotImplementedError

    def _apply(self, observations: dict[str, NDArray[np.float32]]) -> dict[str, NDArray[np.float32]]:
        if not observations:
            return observations
        agents = list(observations)
        stacked = np.stack([observations[a] for a in agents])
        out = self._transform(stacked)
        space = self._base._obs_space
        np.clip(out, space.low, space.high, out=out)
        return dict(zip(agents, out, strict=True))

    def seed_stress(self, seed: int) -> None:
        """Reseed this wrapper's generator only (the env's generator is untouched)."""
        self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(self._spawn_key,)))

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self.seed_stress(seed)
        elif self._rng is None:
            self._rng = np.random.default_rng()
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._apply(obs), infos

    def step(self, actions: dict[str, Any]):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        return self._apply(obs), rewards, terms, truncs, infos


class GaussianObservationNoise(_ObservationStress):
    """Add zero-mean Gaussian noise of standard deviation ``sigma`` to coordinate entries.

    Args:
        env: A spin_envs parallel env (possibly wrapped).
        sigma: Noise standard deviation in arena units, ``>= 0``.
    """

    _spawn_key = 1

    def __init__(self, env: Any, sigma: float) -> None:
        if not np.isfinite(sigma) or sigma < 0:
            raise ValueError(f"sigma={sigma!r} is invalid: expected a finite number >= 0")
        super().__init__(env)
        self.sigma = float(sigma)

    def _transform(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        noise = self._rng.normal(0.0, self.sigma, size=obs.shape) * self._coordinate_mask(obs)
        return (obs + noise).astype(np.float32)


class CoordinateDropout(_ObservationStress):
    """Drop (set to 0) each coordinate entry independently with probability ``rate``.

    Args:
        env: A spin_envs parallel env (possibly wrapped).
        rate: Drop probability in ``[0, 1]``.
    """

    _spawn_key = 2

    def __init__(self, env: Any, rate: float) -> None:
        if not np.isfinite(rate) or not 0.0 <= rate <= 1.0:
            raise ValueError(f"rate={rate!r} is invalid: expected a number in [0, 1]")
        super().__init__(env)
        self.rate = float(rate)

    def _transform(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        drop = (self._rng.random(obs.shape) < self.rate) & self._coordinate_mask(obs)
        return np.where(drop, np.float32(0.0), obs).astype(np.float32)
