"""Peer search and observations of every copy: a scan of every pair, or a cell grid (for large swarms)."""

from __future__ import annotations

import numpy as np

from spin_envs.kernels.grid import build_grid, inline, jit


@inline
def _gather_dense(p, i, r2, d2s, js):  # pragma: no cover - compiled
    """Peers of agent ``i`` within ``√r2`` among all agents of one copy ``p`` ``(N, 2)``, in index order; returns the count."""
    count = 0
    xi, yi = p[i, 0], p[i, 1]
    for j in range(p.shape[0]):
        dx = p[j, 0] - xi
        dy = p[j, 1] - yi
        d2 = dx * dx + dy * dy
        if d2 <= r2 and j != i:
            d2s[count] = d2
            js[count] = j
            count += 1
    return count


@inline
def _gather_grid(p, i, r2, d2s, js, cx, cy, start, members, width, sorted_xy):  # pragma: no cover - compiled
    """Peers of agent ``i`` within ``√r2`` among the 3 × 3 cells around its own (any order); returns the count.

    ``d2s`` and ``js`` need one spare slot: every candidate is written and the count moves
    on only for a peer, which avoids a mispredicted branch per candidate.
    """
    count = 0
    xi, yi = p[i, 0], p[i, 1]
    low, high = max(cy[i] - 1, 0), min(cy[i] + 2, width)
    for gx in range(max(cx[i] - 1, 0), min(cx[i] + 2, width)):
        # Cells gx·width + gy for consecutive gy are consecutive in ``members``: one range per row.
        for q in range(start[gx * width + low], start[gx * width + high]):
            dx = sorted_xy[q, 0] - xi
            dy = sorted_xy[q, 1] - yi
            d2 = dx * dx + dy * dy
            j = members[q]
            d2s[count] = d2
            js[count] = j
            count += (d2 <= r2) & (j != i)
    return count


@inline
def _rank(d2s, js, count, a):  # pragma: no cover - compiled
    """Rank of candidate ``a`` by ``(d², index)`` among ``count`` candidates: branch-free, cheaper than sorting a handful."""
    da, ja = d2s[a], js[a]
    rank = 0
    for b in range(count):
        rank += (d2s[b] < da) | ((d2s[b] == da) & (js[b] < ja))
    return rank


@jit
def _cell_grid(p, radius, side):  # pragma: no cover - compiled
    """The cell grid of one copy ``p`` ``(N, 2)``, with its positions in cell order ``(N, 2)``."""
    cx, cy, start, members, width = build_grid(p, radius, side)
    # Positions in cell order, so that the scan of a row of cells reads memory in sequence.
    sorted_xy = np.empty((p.shape[0], 2))
    for q in range(p.shape[0]):
        sorted_xy[q, 0] = p[members[q], 0]
        sorted_xy[q, 1] = p[members[q], 1]
    return cx, cy, start, members, width, sorted_xy


@jit
def nearest_peers(pos, radius, k, side, index, mask, grid=None):  # pragma: no cover - compiled
    """The ``k`` nearest peers of every agent within ``radius`` (inclusive), nearest first, ties by index.

    Args:
        pos: ``(E, N, 2)`` positions.
        index: ``(E, N, k)`` int64 output, peer indices (0 in empty slots).
        mask: ``(E, N, k)`` bool output, True where the slot holds a peer.
        grid: ``None`` scans every pair; anything else searches a cell grid (the same result,
            faster for large swarms; see :func:`~spin_envs.kernels.grid.grid_for`). ``None``
            is a type to numba, so the dense kernel compiles without the grid's code.
    """
    n = pos.shape[1]
    r2 = radius * radius
    d2s = np.empty(n + 1)  # a spare slot for the branch-free gather
    js = np.empty(n + 1, np.int64)
    index[:] = 0
    mask[:] = False
    if k == 0 or n < 2:
        return
    for e in range(pos.shape[0]):
        p = pos[e]
        if grid is not None:
            cx, cy, start, members, width, sorted_xy = _cell_grid(p, radius, side)
        for i in range(n):
            if grid is None:
                count = _gather_dense(p, i, r2, d2s, js)
            else:
                count = _gather_grid(p, i, r2, d2s, js, cx, cy, start, members, width, sorted_xy)
            for a in range(count):
                rank = _rank(d2s, js, count, a)
                if rank < k:
                    index[e, i, rank] = js[a]
                    mask[e, i, rank] = True


@jit
def observe(pos, vel, tgt, radius, k, side, shift, obs, grid=None):  # pragma: no cover - compiled
    """Write observations ``(E, N, 4 + 2M + 3k)`` float32 of every copy.

    Layout per agent: own position (2), own velocity (2), targets relative to the agent
    (2M), relative positions of the ``k`` nearest peers within ``radius`` (inclusive;
    nearest first, ties by index; zero in empty slots) (2k), peer mask (k).

    Args:
        shift: ``(E, N, 2)`` displacement each agent adds to the position it reports to its
            peers (byzantine agents), or an empty ``(0, 0, 2)`` array for none. Peers are
            still chosen and ranked by true distance; a shifted relative position is clipped
            into ``[−2·side, 2·side]`` (the observation space).
        grid: ``None`` scans every pair for peers, anything else a cell grid (as in
            :func:`nearest_peers`).
    """
    n, m = pos.shape[1], tgt.shape[1]
    t_end = 4 + 2 * m
    r2 = radius * radius
    d2s = np.empty(n + 1)  # a spare slot for the branch-free gather
    js = np.empty(n + 1, np.int64)
    shifted = shift.shape[0] > 0
    bound = 2.0 * side
    for e in range(pos.shape[0]):
        p = pos[e]
        if grid is not None:
            cx, cy, start, members, width, sorted_xy = _cell_grid(p, radius, side)
        out = obs[e]
        for i in range(n):
            row = out[i]  # one agent's row: 1-d indexing in the loops below
            x, y = p[i, 0], p[i, 1]
            row[0] = x
            row[1] = y
            row[2] = vel[e, i, 0]
            row[3] = vel[e, i, 1]
            for q in range(m):
                row[4 + 2 * q] = tgt[e, q, 0] - x
                row[5 + 2 * q] = tgt[e, q, 1] - y
            row[t_end:] = 0.0
            if k == 0:
                continue
            if grid is None:
                count = _gather_dense(p, i, r2, d2s, js)
            else:
                count = _gather_grid(p, i, r2, d2s, js, cx, cy, start, members, width, sorted_xy)
            for a in range(count):
                rank = _rank(d2s, js, count, a)
                if rank < k:
                    j = js[a]
                    if shifted:
                        row[t_end + 2 * rank] = min(max((p[j, 0] + shift[e, j, 0]) - x, -bound), bound)
                        row[t_end + 2 * rank + 1] = min(max((p[j, 1] + shift[e, j, 1]) - y, -bound), bound)
                    else:
                        row[t_end + 2 * rank] = p[j, 0] - x
                        row[t_end + 2 * rank + 1] = p[j, 1] - y
                    row[t_end + 2 * k + rank] = 1.0
