"""Sequential body exclusion: the prototype's pair-by-pair sweeps, exactly, at any N.

The prototype visits the pairs ``i < j`` in index order, up to 3 sweeps; a pair closer
than ``2r − 1e−6`` (and farther than 1e−9) is pushed apart along its normal by half the
penetration each, both velocities are multiplied by 0.6, both agents are clamped into
the arena (no velocity change), and a sweep without a push ends the loop. A push moves
agents, so whether a later pair overlaps depends on the pushes before it.

A plain double loop costs O(N²) per sweep. This implementation visits only the pairs
that can matter, in the same order: those overlapping at the start of the sweep, and
those that gain a member pushed earlier in the sweep (found among candidate pairs within
``2r + slack`` and visited through a heap keyed on the pair's index order). A pair whose
members both stay put keeps its distance, so it needs no visit. If an agent is pushed
farther than the slack allows within one sweep, the sweep is redone from its start with
a wider candidate radius, so the result is always the plain loop's.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from spin_envs.config import WorldConfig

FloatArray = NDArray[np.float64]

#: The prototype's rounding slack: a just-separated pair (4 − 1e−15) is not pushed again.
PUSH_TOLERANCE = 1e-6


def _candidates(positions: FloatArray, radius: float) -> list[list[int]]:
    """Neighbour lists of every agent within ``radius`` (inclusive)."""
    n = len(positions)
    if n <= 256:
        diff = positions[:, None, :] - positions[None, :, :]
        close = np.einsum("ijk,ijk->ij", diff, diff) <= radius * radius
        np.fill_diagonal(close, False)
        i, j = np.nonzero(close)
    else:
        pairs = cKDTree(positions).query_pairs(radius, output_type="ndarray")
        i = np.concatenate([pairs[:, 0], pairs[:, 1]])
        j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.argsort(i, kind="stable")
    i, j = i[order], j[order]
    bounds = np.searchsorted(i, np.arange(n + 1))
    j_list = j.tolist()
    return [j_list[bounds[a] : bounds[a + 1]] for a in range(n)]


def _sweep(
    x: list[list[float]], v: list[list[float]], neighbours: list[list[int]], cfg: WorldConfig
) -> tuple[bool, list[float]]:
    """One sweep over the relevant pairs in index order, in place on Python lists.

    Returns:
        ``(pushed, moved)``: whether any pair was pushed, and each agent's total
        displacement in this sweep.
    """
    n = len(x)
    gap, limit, factor = cfg.min_distance, cfg.min_distance - PUSH_TOLERANCE, cfg.push_velocity_factor
    side = cfg.arena_size
    moved = [0.0] * n
    heap: list[int] = []
    for a in range(n):
        xa = x[a]
        for b in neighbours[a]:
            if b > a and math.hypot(xa[0] - x[b][0], xa[1] - x[b][1]) < limit:
                heap.append(a * n + b)
    heapq.heapify(heap)
    seen: set[int] = set()
    pushed = False
    while heap:
        code = heapq.heappop(heap)
        if code in seen:
            continue
        seen.add(code)
        a, b = divmod(code, n)
        xa, xb = x[a], x[b]
        dx, dy = xa[0] - xb[0], xa[1] - xb[1]
        dist = math.hypot(dx, dy)
        if not 1e-9 < dist < limit:
            continue
        half = 0.5 * (gap - dist) / dist
        for agent, sign in ((a, 1.0), (b, -1.0)):
            p = x[agent]
            old0, old1 = p[0], p[1]
            p[0] = min(max(p[0] + sign * half * dx, 0.0), side)
            p[1] = min(max(p[1] + sign * half * dy, 0.0), side)
            moved[agent] += math.hypot(p[0] - old0, p[1] - old1)
            v[agent][0] *= factor
            v[agent][1] *= factor
            # Later pairs of a pushed agent may now overlap: queue them in index order.
            for c in neighbours[agent]:
                lo, hi = (agent, c) if agent < c else (c, agent)
                later = lo * n + hi
                if later > code and later not in seen:
                    heapq.heappush(heap, later)
        pushed = True
    return pushed, moved


def resolve_overlaps_sequential(positions: FloatArray, velocities: FloatArray, cfg: WorldConfig) -> None:
    """The prototype's body exclusion (see the module docstring), in place on ``(N, 2)`` arrays."""
    n = len(positions)
    if n < 2 or cfg.min_distance <= 0 or cfg.exclusion_sweeps == 0:
        return
    x, v = positions.tolist(), velocities.tolist()
    slack = cfg.min_distance
    for _ in range(cfg.exclusion_sweeps):
        start_x, start_v = [p[:] for p in x], [q[:] for q in v]
        while True:
            neighbours = _candidates(np.array(x), cfg.min_distance + slack)
            pushed, moved = _sweep(x, v, neighbours, cfg)
            # Two agents can close in by at most the sum of their displacements; the
            # candidates were complete if no two agents moved more than the slack.
            top = sorted(moved)[-2:]
            if sum(top) <= slack:
                break
            x, v = [p[:] for p in start_x], [q[:] for q in start_v]
            slack = 2.0 * sum(top) + cfg.min_distance
        if not pushed:
            break
    positions[:] = x
    velocities[:] = v
