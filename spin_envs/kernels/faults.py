"""Fault draws and their effects on actions and observations, for every copy at once.

Every draw is a pure function of a copy's stream key, its observation counter and an item
number (:func:`~spin_envs.kernels.stress.uniform`, the stress layers' hash), so copy ``e``
of a batched world draws what a single env with the same key draws, whatever the others do.
"""

from __future__ import annotations

import math

import numpy as np

from spin_envs.kernels.grid import jit
from spin_envs.kernels.stress import uniform

#: Onset of a fault that never happens (no episode is this long).
NEVER = np.iinfo(np.int64).max


@jit
def draw_onsets(keys, counters, rate, horizon, out):  # pragma: no cover - compiled
    """Each agent is struck with probability ``rate``, at a step uniform in ``{1, …, horizon}``.

    Args:
        keys: ``(C,)`` uint64 stream keys of the copies being reset.
        counters: ``(C,)`` uint64 observation counters of their reset observations.
        rate: Probability that an agent is struck during the episode.
        horizon: Episode length ``T``.
        out: ``(C, N)`` int64 output, the step at which each agent is struck (:data:`NEVER`
            for an agent that is spared).
    """
    for c in range(out.shape[0]):
        for i in range(out.shape[1]):
            if uniform(keys[c], counters[c], 2 * i) < rate:
                # v < 1, but v·T may round up to T itself: the min keeps the step in range.
                step = int(math.floor(uniform(keys[c], counters[c], 2 * i + 1) * horizon))
                out[c, i] = 1 + min(step, horizon - 1)
            else:
                out[c, i] = NEVER


@jit
def draw_shifts(keys, counters, rate, size, out):  # pragma: no cover - compiled
    """Each agent lies with probability ``rate``, by a displacement of length ``size`` in a uniform direction.

    Args:
        keys: ``(C,)`` uint64 stream keys of the copies being reset.
        counters: ``(C,)`` uint64 observation counters of their reset observations.
        out: ``(C, N, 2)`` float64 output, each agent's displacement (0 for an honest agent).
    """
    for c in range(out.shape[0]):
        for i in range(out.shape[1]):
            if uniform(keys[c], counters[c], 2 * i) < rate:
                angle = 2.0 * math.pi * uniform(keys[c], counters[c], 2 * i + 1)
                out[c, i, 0] = size * math.cos(angle)
                out[c, i, 1] = size * math.sin(angle)
            else:
                out[c, i, 0] = 0.0
                out[c, i, 1] = 0.0


@jit
def hold_faulty(act, vel, failed_at, stuck_at, t_next):  # pragma: no cover - compiled
    """Zero the actions of failed and stuck agents for the step to ``t_next``, and stop the failed ones.

    Args:
        act: ``(E, N, 5)`` float64 actions, changed in place.
        vel: ``(E, N, 2)`` float64 velocities, changed in place (0 for a failed agent, so that
            it neither moves nor coasts).
        failed_at: ``(E, N)`` int64 failure steps.
        stuck_at: ``(E, N)`` int64 actuator-stall steps.
        t_next: ``(E,)`` int64, the step count after this step.
    """
    for e in range(act.shape[0]):
        t = t_next[e]
        for i in range(act.shape[1]):
            failed = t >= failed_at[e, i]
            if failed or t >= stuck_at[e, i]:
                for a in range(5):
                    act[e, i, a] = 0.0
            if failed:
                vel[e, i, 0] = 0.0
                vel[e, i, 1] = 0.0


@jit
def lose_links(obs, keys, counters, rate, peer_start, mask_start):  # pragma: no cover - compiled
    """Lose each occupied peer slot with probability ``rate``: its relative position and its mask set to 0.

    Args:
        obs: ``(E, N, D)`` float32, changed in place.
        keys: ``(E,)`` uint64 stream keys.
        counters: ``(E,)`` uint64 observation counters.
        peer_start: Index of the first peer coordinate.
        mask_start: Index of the first peer-mask entry (``k = D − mask_start`` slots).
    """
    k = obs.shape[2] - mask_start
    for e in range(obs.shape[0]):
        for i in range(obs.shape[1]):
            for s in range(k):
                if obs[e, i, mask_start + s] > 0.5 and uniform(keys[e], counters[e], i * k + s) < rate:
                    obs[e, i, peer_start + 2 * s] = 0.0
                    obs[e, i, peer_start + 2 * s + 1] = 0.0
                    obs[e, i, mask_start + s] = 0.0


@jit
def zero_failed(obs, failed_at, t):  # pragma: no cover - compiled
    """Set the whole observation row of every failed agent (``t >= failed_at``) to 0, in place.

    Args:
        obs: ``(E, N, D)`` float32.
        failed_at: ``(E, N)`` int64 failure steps.
        t: ``(E,)`` int64 step counts.
    """
    for e in range(obs.shape[0]):
        for i in range(obs.shape[1]):
            if t[e] >= failed_at[e, i]:
                obs[e, i, :] = 0.0


@jit
def survivor_mean(values, alive, empty, out):  # pragma: no cover - compiled
    """Mean of each copy's ``values`` over its surviving agents, ``empty`` for a copy with none.

    Args:
        values: ``(E, N)`` float64.
        alive: ``(E, N)`` bool.
        empty: The value of a copy with no survivor.
        out: ``(E,)`` float64 output.
    """
    for e in range(values.shape[0]):
        total = 0.0
        count = 0
        for i in range(values.shape[1]):
            if alive[e, i]:
                total += values[e, i]
                count += 1
        out[e] = total / count if count else empty
