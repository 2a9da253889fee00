"""Stress wrappers: they degrade what every controller sees, never the true state.

Both wrappers act on the *coordinate entries* of each observation: own position,
own velocity, the relative target positions and the relative positions of the
peer slots that hold a peer. Padding of empty peer slots and the peer mask are left
alone. Spaces and the agent set are unchanged; noisy values are clipped into the
observation space (whose coordinate bounds are ``±2L``, so this binds only for
noise far beyond the paper's σ ≤ 4).

Each wrapper draws from its own stream, keyed from the seed passed to ``reset`` (with a
wrapper-specific spawn key) and counted per observation, so a seeded run is reproducible,
the env's own generator is not consumed, and copy ``e`` of ``spin_envs.make_vec(...,
noise_sigma=σ)`` seeded with ``s`` sees exactly what this wrapper shows after
``reset(seed=s + e)``: both call the same kernel
(:func:`spin_envs.kernels.stress_observations`).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from pettingzoo.utils.wrappers import BaseParallelWrapper

from spin_envs.env import SwarmEnv
from spin_envs.world import Stress, apply_stress


class _ObservationStress(BaseParallelWrapper):  # type: ignore[misc]  # pettingzoo ships no type information
    """Common machinery: the stream key and counter, and the per-observation transform."""

    kind: ClassVar[str]

    def __init__(self, env: Any, level: float) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, SwarmEnv):
            raise TypeError(f"{type(self).__name__} wraps spin_envs environments, got {type(base).__name__}")
        self._base: SwarmEnv = base
        self.stress = Stress(self.kind, float(level))
        self._key: np.uint64 | None = None
        self._counter = 0

    @property
    def max_cycles(self) -> int:
        return self._base.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        self._base.max_cycles = value

    def state(self) -> NDArray[np.float32]:
        result: NDArray[np.float32] = self.env.state()
        return result

    def _apply(
        self, observations: dict[str, NDArray[np.float32]], terminations: dict[str, bool] | None = None
    ) -> dict[str, NDArray[np.float32]]:
        if not observations:
            return observations
        if self._key is None:
            self.seed_stress(None)
        agents = list(observations)
        base = self._base
        n = base.config.n_agents
        rows = None if len(agents) == n else [base._index[a] for a in agents]
        if rows is None:
            stacked = np.stack([observations[a] for a in agents])[None]
        else:
            # Rows at the agents' own indices, so that each entry draws what it draws in a
            # batched world, where failed agents keep their rows.
            stacked = np.zeros((1, n, base.obs_dim), np.float32)
            stacked[0, rows] = np.stack([observations[a] for a in agents])
        keys = np.array([self._key], np.uint64)
        counters = np.array([self._counter], np.uint64)
        world = base.world
        apply_stress(stacked, self.stress, keys, counters, world.layout, world.obs_low, world.obs_high)
        self._counter += 1
        out = dict(zip(agents, stacked[0] if rows is None else stacked[0, rows], strict=True))
        if terminations:
            # A failed agent's last observation stays the zero row the world gave it.
            for agent, failed in terminations.items():
                if failed:
                    out[agent] = observations[agent]
        return out

    def seed_stress(self, seed: int | None) -> None:
        """Rekey this wrapper's stream only (the env's generator is untouched); ``None`` draws a fresh key."""
        self._key = self.stress.stream_key(seed)
        self._counter = 0

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:
        if seed is not None:
            self.seed_stress(seed)
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._apply(obs), infos

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any], dict[str, Any], dict[str, Any], dict[str, Any]]:
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        failures = terms if self._base.world.faults.attrition_rate > 0 else None
        return self._apply(obs, failures), rewards, terms, truncs, infos

    def render(self, mode: str | None = None) -> Any:
        """Render the true state, as :meth:`spin_envs.env.SwarmEnv.render` (``mode`` too, which
        RLlib's ``ParallelPettingZooEnv.render`` passes); the stress never shows in a frame."""
        return self.env.render(mode)


class GaussianObservationNoise(_ObservationStress):
    """Add zero-mean Gaussian noise of standard deviation ``sigma`` to coordinate entries.

    Args:
        env: A spin_envs parallel env (possibly wrapped).
        sigma: Noise standard deviation in arena units, ``>= 0``.
    """

    kind = "noise"

    def __init__(self, env: Any, sigma: float) -> None:
        if not isinstance(sigma, (int, float, np.number)) or not math.isfinite(sigma) or sigma < 0:
            raise ValueError(f"sigma={sigma!r} is invalid: expected a finite number >= 0")
        super().__init__(env, sigma)
        self.sigma = float(sigma)


class CoordinateDropout(_ObservationStress):
    """Drop (set to 0) each coordinate entry independently with probability ``rate``.

    Args:
        env: A spin_envs parallel env (possibly wrapped).
        rate: Drop probability in ``[0, 1]``.
    """

    kind = "dropout"

    def __init__(self, env: Any, rate: float) -> None:
        if not isinstance(rate, (int, float, np.number)) or not math.isfinite(rate) or not 0.0 <= rate <= 1.0:
            raise ValueError(f"rate={rate!r} is invalid: expected a number in [0, 1]")
        super().__init__(env, rate)
        self.rate = float(rate)


def stress_layers(noise_sigma: float = 0.0, dropout_rate: float = 0.0) -> tuple[Stress, ...]:
    """The stress layers of ``make(..., noise_sigma=, dropout_rate=)``, noise first, validated.

    Raises:
        ValueError: naming the option, for NaN, inf, negative values or a rate above 1.
    """
    for name, value in (("noise_sigma", noise_sigma), ("dropout_rate", dropout_rate)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not math.isfinite(value):
            raise ValueError(f"{name}={value!r} is invalid: expected a finite number >= 0")
        if value < 0:
            raise ValueError(f"{name}={value!r} is invalid: expected a number >= 0")
    if dropout_rate > 1:
        raise ValueError(f"dropout_rate={dropout_rate!r} is invalid: expected a rate in [0, 1]")
    layers = []
    if noise_sigma > 0:
        layers.append(Stress("noise", float(noise_sigma)))
    if dropout_rate > 0:
        layers.append(Stress("dropout", float(dropout_rate)))
    return tuple(layers)
