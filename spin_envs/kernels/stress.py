"""Observation stress (noise, dropout) from counter-based random streams, in place."""

from __future__ import annotations

import math

import numpy as np

from spin_envs.kernels.grid import jit

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@jit
def _mix(z):  # pragma: no cover - compiled
    # SplitMix64's finaliser: a bijection on 64-bit words that scrambles every input bit.
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@jit
def uniform(key, counter, item):  # pragma: no cover - compiled
    """A uniform draw in ``(0, 1)`` that depends only on ``(key, counter, item)``."""
    z = _mix(key ^ _mix(counter * _GOLDEN + np.uint64(item)))
    return (float(z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@jit
def stress_observations(obs, keys, counters, kind, level, peer_start, mask_start, low, high):  # pragma: no cover
    """Gaussian noise (``kind == 0``) or coordinate dropout (``kind == 1``) on coordinate entries, in place.

    Coordinate entries are own position and velocity, the relative targets and the relative
    positions of the peer slots that hold a peer (read from the peer mask); padding and the
    mask are left alone. Every draw is a pure function of the copy's ``keys[e]``, its
    ``counters[e]`` (which observation of the copy's stream this is) and the entry, so that
    copy ``e`` of a batched world draws what a single env with the same key draws. Noisy
    values are clipped into ``[low, high]`` (the observation space).

    Args:
        obs: ``(E, N, D)`` float32, changed in place.
        keys: ``(E,)`` uint64 stream keys.
        counters: ``(E,)`` uint64 observation counters.
        level: Noise standard deviation, or drop probability.
        low: ``(D,)`` float32 lower bounds.
        high: ``(D,)`` float32 upper bounds.
    """
    n, d = obs.shape[1], obs.shape[2]
    for e in range(obs.shape[0]):
        key, counter = keys[e], counters[e]
        for i in range(n):
            for q in range(mask_start):
                if q >= peer_start and obs[e, i, mask_start + (q - peer_start) // 2] <= 0.5:
                    continue
                item = 2 * (i * d + q)
                if kind == 0:
                    u1 = uniform(key, counter, item)
                    u2 = uniform(key, counter, item + 1)
                    z = math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
                    value = np.float32(float(obs[e, i, q]) + level * z)
                    obs[e, i, q] = min(max(value, low[q]), high[q])
                elif uniform(key, counter, item) < level:
                    obs[e, i, q] = 0.0
