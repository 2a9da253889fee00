"""Body contacts of every copy: overlapping peers and wall contacts, per agent.

One test of each, shared by the safety penalties of the shaped reward
(:func:`spin_envs.contacts.safety_penalties`) and the leaderboard's safety metrics: a pair
overlaps when its centre distance ``√(dx² + dy²)`` is strictly below ``threshold``; an agent
touches a wall when its centre is strictly closer than ``reach`` to one of the four.
"""

from __future__ import annotations

import math

import numpy as np

from spin_envs.kernels.grid import build_grid, inline, jit, later_candidates


@inline
def _overlap(p, i, j, threshold):  # pragma: no cover - compiled
    """Whether agents ``i`` and ``j`` of one copy ``p`` ``(N, 2)`` are closer than ``threshold``."""
    dx = p[i, 0] - p[j, 0]
    dy = p[i, 1] - p[j, 1]
    return math.sqrt(dx * dx + dy * dy) < threshold


@jit
def body_contacts(pos, threshold, reach, side, overlaps, walls, grid=None):  # pragma: no cover - compiled
    """Overlapping peers and wall contact of every agent of every copy.

    Args:
        pos: ``(E, N, 2)`` positions, index order ``"enc"`` (copy, agent, coordinate).
        threshold: A pair overlaps when ``√(dx² + dy²) < threshold``; ``<= 0``: never.
        reach: An agent touches a wall when ``min(x, side − x) < reach`` or
            ``min(y, side − y) < reach``; ``-inf``: never.
        side: Arena side ``L``; it also sizes the cell grid.
        overlaps: ``(E, N)`` int64 output, the number of peers each agent overlaps (a pair
            counts once for each of its two agents).
        walls: ``(E, N)`` bool output, True where the agent touches a wall.
        grid: ``None`` scans every pair; anything else a cell grid at least ``threshold`` wide
            (the same result, faster for large swarms; see :func:`~spin_envs.kernels.grid.grid_for`).
    """
    e, n = pos.shape[0], pos.shape[1]
    later = np.empty(n, np.int64)
    for c in range(e):
        p = pos[c]
        for i in range(n):
            overlaps[c, i] = 0
            x, y = p[i, 0], p[i, 1]
            walls[c, i] = min(x, side - x) < reach or min(y, side - y) < reach
        if threshold <= 0.0 or n < 2:
            continue
        if grid is None:
            for i in range(n):
                for j in range(i + 1, n):
                    if _overlap(p, i, j, threshold):
                        overlaps[c, i] += 1
                        overlaps[c, j] += 1
        else:
            cx, cy, start, members, width = build_grid(p, threshold, side)
            for i in range(n):
                count = later_candidates(i, cx, cy, start, members, width, later)
                for q in range(count):
                    j = later[q]
                    if _overlap(p, i, j, threshold):
                        overlaps[c, i] += 1
                        overlaps[c, j] += 1
