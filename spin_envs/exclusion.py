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

from spin_envs.config import WorldConfig
from spin_envs.core import _pairs_within

FloatArray = NDArray[np.float64]

#: The prototype's rounding slack: a just-separated pair (4 − 1e−15) is not pushed again.
PUSH_TOLERANCE = 1e-6


def _candidate_pairs(positions: FloatArray, radius: float) -> tuple[NDArray[np.intp], NDArray[np.intp], FloatArray]:
    """Pairs ``i < j`` within ``radius`` (inclusive), from the world core's pair query, and their distances."""
    i, j = _pairs_within(positions, radius)
    return i, j, np.hypot(positions[i, 0] - positions[j, 0], positions[i, 1] - positions[j, 1])


class _Neighbours:
    """Symmetric candidate adjacency in CSR form; lists are built only for agents that move."""

    def __init__(self, n: int, i: NDArray[np.intp], j: NDArray[np.intp]) -> None:
        src, dst = np.concatenate([i, j]), np.concatenate([j, i])
        order = np.argsort(src, kind="stable")
        self.indptr = np.searchsorted(src[order], np.arange(n + 1))
        self.indices = dst[order]
        self._lists: dict[int, list[int]] = {}

    def of(self, agent: int) -> list[int]:
        got = self._lists.get(agent)
        if got is None:
            got = self.indices[self.indptr[agent] : self.indptr[agent + 1]].tolist()
            self._lists[agent] = got
        return got


class _Lazy(dict):
    """Rows of an ``(N, 2)`` array as Python lists, converted on first use (only touched agents)."""

    def __init__(self, array: FloatArray) -> None:
        super().__init__()
        self.array = array

    def __missing__(self, agent: int) -> list[float]:
        row = self.array[agent].tolist()
        self[agent] = row
        return row

    def write_back(self, out: FloatArray) -> None:
        if self:
            rows = np.fromiter(self.keys(), dtype=np.intp, count=len(self))
            out[rows] = np.array(list(self.values()))


def _sweep(
    x: _Lazy, v: _Lazy, start: list[int], neighbours: _Neighbours, cfg: WorldConfig
) -> tuple[bool, dict[int, float]]:
    """One sweep over the relevant pairs in index order, in place on lazily converted rows.

    Args:
        x: Positions, rows as ``[x, y]`` lists.
        v: Velocities, rows as ``[vx, vy]`` lists.
        start: Codes ``i·N + j`` of the pairs overlapping at the start of the sweep.
        neighbours: Candidate adjacency.
        cfg: World configuration.

    Returns:
        ``(pushed, moved)``: whether any pair was pushed, and the total displacement
        in this sweep of every agent that moved.
    """
    n = len(x.array)
    gap, limit, factor = cfg.min_distance, cfg.min_distance - PUSH_TOLERANCE, cfg.push_velocity_factor
    side = cfg.arena_size
    moved: dict[int, float] = {}
    heap = list(start)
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
            moved[agent] = moved.get(agent, 0.0) + math.hypot(p[0] - old0, p[1] - old1)
            v[agent][0] *= factor
            v[agent][1] *= factor
            # Later pairs of a pushed agent may now overlap: queue them in index order.
            for c in neighbours.of(agent):
                later = agent * n + c if agent < c else c * n + agent
                if later > code and later not in seen:
                    heapq.heappush(heap, later)
        pushed = True
    return pushed, moved


def resolve_overlaps_sequential(positions: FloatArray, velocities: FloatArray, cfg: WorldConfig) -> None:
    """The prototype's body exclusion (see the module docstring), in place on ``(N, 2)`` arrays."""
    n = len(positions)
    if n < 2 or cfg.min_distance <= 0 or cfg.exclusion_sweeps == 0:
        return
    limit = cfg.min_distance - PUSH_TOLERANCE
    slack = cfg.min_distance
    for _ in range(cfg.exclusion_sweeps):
        while True:
            i, j, d = _candidate_pairs(positions, cfg.min_distance + slack)
            hit = (d < limit) & (d > 1e-9)
            if not hit.any():
                return  # nothing overlaps: this sweep, and every later one, pushes nothing
            x, v = _Lazy(positions), _Lazy(velocities)
            start = (i[hit].astype(np.int64) * n + j[hit]).tolist()
            pushed, moved = _sweep(x, v, start, _Neighbours(n, i, j), cfg)
            # Two agents close in by at most the sum of their displacements, so the
            # candidates were complete if no two agents moved more than the slack.
            top = sorted(moved.values())[-2:]
            if sum(top) <= slack:
                break
            slack = 2.0 * sum(top) + cfg.min_distance
        x.write_back(positions)
        v.write_back(velocities)
        if not pushed:
            return
