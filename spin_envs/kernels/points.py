"""Nearest target points, the one-pass action check, and the two nearest lattice points."""

from __future__ import annotations

import math

import numpy as np

from spin_envs.kernels.grid import jit


@jit
def nearest_points(pos, points, dist, owner):  # pragma: no cover - compiled
    """Distance of every agent to its nearest point and that point's index (ties to the lower index).

    Args:
        pos: ``(E, N, 2)`` positions.
        points: ``(E, M, 2)`` points of each copy, ``M >= 1``.
        dist: ``(E, N)`` float64 output, ``min_q ‖x_i − p_q‖``.
        owner: ``(E, N)`` int64 output, the first ``q`` attaining it.
    """
    for e in range(pos.shape[0]):
        for i in range(pos.shape[1]):
            best = np.inf
            who = 0
            for q in range(points.shape[1]):
                dx = pos[e, i, 0] - points[e, q, 0]
                dy = pos[e, i, 1] - points[e, q, 1]
                d2 = dx * dx + dy * dy
                if d2 < best:
                    best = d2
                    who = q
            # sqrt is monotone and correctly rounded: the root of the least d² is the least distance.
            dist[e, i] = math.sqrt(best)
            owner[e, i] = who


@jit
def action_status(a):  # pragma: no cover - compiled
    """One pass over actions ``(E, N, 5)`` float64: ``(0, 0, 0)`` if every entry is finite and in
    ``[0, 1]``, else ``(1, e, i)`` for the first row with NaN or inf, or (when none has)
    ``(2, e, i)`` for the first row with a value outside ``[0, 1]``."""
    out_e, out_i = -1, -1
    for e in range(a.shape[0]):
        for i in range(a.shape[1]):
            for c in range(a.shape[2]):
                value = a[e, i, c]
                if not math.isfinite(value):
                    return 1, e, i
                if (value < 0.0 or value > 1.0) and out_e < 0:
                    out_e, out_i = e, i
    if out_e >= 0:
        return 2, out_e, out_i
    return 0, 0, 0


@jit
def nearest_two_into(points, pos, first, second, owner):  # pragma: no cover - compiled
    """Squared distances from each point to its nearest and second-nearest agent, and the nearest's index.

    Args:
        points: ``(P, 2)`` query points.
        pos: ``(E, N, 2)`` agents.
        first, second: ``(E, P)`` float64 outputs (``second`` is ``inf`` for a single agent).
        owner: ``(E, P)`` int64 output, ties to the lower agent index.
    """
    for e in range(pos.shape[0]):
        for p in range(points.shape[0]):
            best = np.inf
            runner = np.inf
            who = 0
            for i in range(pos.shape[1]):
                dx = points[p, 0] - pos[e, i, 0]
                dy = points[p, 1] - pos[e, i, 1]
                d2 = dx * dx + dy * dy
                if d2 < best:
                    runner = best
                    best = d2
                    who = i
                elif d2 < runner:
                    runner = d2
            first[e, p], second[e, p], owner[e, p] = best, runner, who
