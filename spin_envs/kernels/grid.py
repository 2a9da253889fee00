"""The uniform cell grid of the neighbour searches, and how every kernel is compiled.

numba, no ``fastmath``: the arithmetic is IEEE double in the order of the plain Python
loops in ``tests/envs``, so results are reproducible bit for bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Up to this many agents a copy scans all pairs; above it, a grid of cells.
DENSE_MAX = 64


def grid_for(n_agents: int) -> bool | None:
    """The ``grid`` argument of the pair kernels for copies of ``n_agents``: ``None`` up to :data:`DENSE_MAX`.

    ``None`` (scan every pair) and ``True`` (a grid of cells) give the same result. ``None``
    is its own type to numba, which then compiles the kernel without the grid's code: a run
    of small swarms never compiles it.
    """
    return None if n_agents <= DENSE_MAX else True


jit = numba.njit(cache=True, nogil=True)
#: Small helpers of the inner loops are inlined at numba's level, not left to LLVM.
inline = numba.njit(cache=True, nogil=True, inline="always")


@jit
def build_grid(p, cell, side):  # pragma: no cover - compiled
    """Counting sort of ``p`` ``(N, 2)`` into square cells of side ``cell``.

    Returns:
        ``(cx, cy, start, members, width)``: each agent's cell coordinates ``(N,)``, the
        ``(width² + 1,)`` offsets into ``members`` ``(N,)`` (agents of a cell in index order).
    """
    n = p.shape[0]
    # A hair wider than asked, so that rounding in ``p / cell`` never splits a pair at the
    # query radius across non-adjacent cells.
    # At most about 2·√N cells per axis: finer grids cost more to clear than they save.
    cell = max(cell * 1.000001, side / min(1023.0, max(1.0, 2.0 * math.sqrt(n))))
    width = int(side / cell) + 1
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    start = np.zeros(width * width + 1, np.int64)
    for i in range(n):
        a = min(max(int(p[i, 0] / cell), 0), width - 1)
        b = min(max(int(p[i, 1] / cell), 0), width - 1)
        cx[i], cy[i] = a, b
        start[a * width + b + 1] += 1
    for c in range(width * width):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    members = np.empty(n, np.int64)
    for i in range(n):
        c = cx[i] * width + cy[i]
        members[fill[c]] = i
        fill[c] += 1
    return cx, cy, start, members, width


@inline
def insert_sorted(out, count, b):  # pragma: no cover - compiled
    """Insert ``b`` into the ascending ``out[:count]``; returns the new count. Insertion sort:
    a handful of candidates, so cheaper than a sort call."""
    q = count
    while q > 0 and out[q - 1] > b:
        out[q] = out[q - 1]
        q -= 1
    out[q] = b
    return count + 1


@inline
def later_candidates(a, cx, cy, start, members, width, out):  # pragma: no cover - compiled
    """Agents ``b > a`` in the 3 × 3 cells around agent ``a``'s cell, ascending, into ``out``; returns the count."""
    count = 0
    for gx in range(max(cx[a] - 1, 0), min(cx[a] + 2, width)):
        for gy in range(max(cy[a] - 1, 0), min(cy[a] + 2, width)):
            c = gx * width + gy
            for k in range(start[c], start[c + 1]):
                b = members[k]
                if b > a:
                    count = insert_sorted(out, count, b)
    return count
