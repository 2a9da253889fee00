"""The prototype's body exclusion: pairs pushed one at a time, in index order, in place."""

from __future__ import annotations

import math

import numpy as np

from spin_envs.kernels.grid import inline, insert_sorted, jit

#: The prototype's rounding slack: a just-separated pair (4 − 1e−15) is not pushed again.
PUSH_TOLERANCE = 1e-6


@jit
def _push_pair(x, v, a, b, gap, limit, factor, side):  # pragma: no cover - compiled
    """The prototype's push of one pair, in place on one copy's ``(N, 2)`` arrays; True if pushed."""
    dx = x[a, 0] - x[b, 0]
    dy = x[a, 1] - x[b, 1]
    dist = math.hypot(dx, dy)
    if not (1e-9 < dist < limit):
        return False
    half = 0.5 * (gap - dist) / dist
    x[a, 0] = min(max(x[a, 0] + half * dx, 0.0), side)
    x[a, 1] = min(max(x[a, 1] + half * dy, 0.0), side)
    x[b, 0] = min(max(x[b, 0] - half * dx, 0.0), side)
    x[b, 1] = min(max(x[b, 1] - half * dy, 0.0), side)
    v[a, 0] *= factor
    v[a, 1] *= factor
    v[b, 0] *= factor
    v[b, 1] *= factor
    return True


@inline
def _may_push(x, a, b, reach2):  # pragma: no cover - compiled
    # A cheap squared-distance test first: ``hypot`` costs ~30× more, and a pair whose d²
    # clears ``limit²`` by a relative 1e−9 is beyond ``limit`` whatever the rounding.
    dx = x[a, 0] - x[b, 0]
    dy = x[a, 1] - x[b, 1]
    return dx * dx + dy * dy < reach2


@jit
def _sequential_dense(x, v, gap, limit, factor, side, sweeps):  # pragma: no cover - compiled
    n = x.shape[0]
    reach2 = limit * limit * (1.0 + 1e-9)
    for _ in range(sweeps):
        pushed = False
        for a in range(n - 1):
            for b in range(a + 1, n):
                if _may_push(x, a, b, reach2) and _push_pair(x, v, a, b, gap, limit, factor, side):
                    pushed = True
        if not pushed:
            return


@inline
def _cell_of(x, i, cell, width):  # pragma: no cover - compiled
    gx = min(max(int(x[i, 0] / cell), 0), width - 1)
    gy = min(max(int(x[i, 1] / cell), 0), width - 1)
    return gx * width + gy


@inline
def _relocate(x, i, cell, width, home, head, nxt, prv):  # pragma: no cover - compiled
    """Move agent ``i`` to the cell of its current position in the linked cell lists."""
    c = _cell_of(x, i, cell, width)
    old = home[i]
    if c == old:
        return
    if prv[i] >= 0:
        nxt[prv[i]] = nxt[i]
    else:
        head[old] = nxt[i]
    if nxt[i] >= 0:
        prv[nxt[i]] = prv[i]
    _push_front(i, c, home, head, nxt, prv)


@inline
def _push_front(i, c, home, head, nxt, prv):  # pragma: no cover - compiled
    """Put agent ``i`` at the front of cell ``c``'s list."""
    home[i] = c
    prv[i] = -1
    nxt[i] = head[c]
    if head[c] >= 0:
        prv[head[c]] = i
    head[c] = i


@inline
def _candidates_above(a, lo, home, head, nxt, width, out):  # pragma: no cover - compiled
    """Agents ``b > lo`` in the 3 × 3 cells around agent ``a``'s cell, ascending, into ``out``; returns the count."""
    count = 0
    gx, gy = home[a] // width, home[a] % width
    for cx in range(max(gx - 1, 0), min(gx + 2, width)):
        for cy in range(max(gy - 1, 0), min(gy + 2, width)):
            b = head[cx * width + cy]
            while b >= 0:
                if b > lo:
                    count = insert_sorted(out, count, b)
                b = nxt[b]
    return count


@inline
def _quadrant(x, a, home, cell, width):  # pragma: no cover - compiled
    """The 2 × 2 cells that hold every agent within ``gap`` of agent ``a``: ``(x0, x1, y0, y1)`` ranges.

    Cells are more than ``2·gap`` wide, so a peer within ``gap`` lies in ``a``'s cell or in
    the neighbour on ``a``'s side of the cell's centre line, along each axis: 4 cells to
    scan instead of 9. (Clamped border cells hold agents outside the arena too, on the right side.)
    """
    gx, gy = home[a] // width, home[a] % width
    x0 = gx - 1 if x[a, 0] < (gx + 0.5) * cell else gx
    y0 = gy - 1 if x[a, 1] < (gy + 0.5) * cell else gy
    return max(x0, 0), min(x0 + 2, width), max(y0, 0), min(y0 + 2, width)


@inline
def _row_may_push(x, a, home, head, nxt, cell, width, reach2):  # pragma: no cover - compiled
    """Whether any agent ``b > a`` is within reach of agent ``a`` now.

    Most rows push nothing; then no position changes within the row and the order of its
    pairs does not matter, so this unordered, branch-light scan settles the row.
    """
    hit = False
    x0, x1, y0, y1 = _quadrant(x, a, home, cell, width)
    for cx in range(x0, x1):
        for cy in range(y0, y1):
            b = head[cx * width + cy]
            while b >= 0:
                hit |= (b > a) & _may_push(x, a, b, reach2)
                b = nxt[b]
    return hit


@inline
def _mark_near(x, i, home, head, nxt, cell, width, reach2, dirty, now):  # pragma: no cover - compiled
    """Mark agent ``i``, just moved, and every agent now within reach of it, with row ``now``."""
    x0, x1, y0, y1 = _quadrant(x, i, home, cell, width)
    for cx in range(x0, x1):
        for cy in range(y0, y1):
            j = head[cx * width + cy]
            while j >= 0:
                if _may_push(x, i, j, reach2):
                    dirty[j] = now
                j = nxt[j]
    dirty[i] = now


@inline
def _room(x, a, home, cell, width, gap, side):  # pragma: no cover - compiled
    """How far agent ``a`` may move before a peer within ``gap`` of it can lie outside its 3 × 3 cells."""
    gx, gy = home[a] // width, home[a] % width
    room = 2.0 * side  # the outer cells reach to the arena's walls, and nothing lies beyond
    if gx > 0:
        room = min(room, x[a, 0] - (gx - 1) * cell)
    if gx < width - 1:
        room = min(room, (gx + 2) * cell - x[a, 0])
    if gy > 0:
        room = min(room, x[a, 1] - (gy - 1) * cell)
    if gy < width - 1:
        room = min(room, (gy + 2) * cell - x[a, 1])
    # Less the query radius, and a hair for the rounding of ``x / cell`` at cell borders. Never
    # below 0: a negative room would take the candidates again and again without a move (an
    # agent outside the arena, given to the kernel directly, or an arena narrower than the
    # gap, all one cell, would give one).
    return max(room - gap - 1e-9 * (cell + side), 0.0)


@jit
def _sequential_grid(x, v, gap, limit, factor, side, sweeps):  # pragma: no cover - compiled
    # The pairs are visited in the double loop's order, a ascending and then b > a ascending,
    # but b runs only over the agents in the 3 × 3 cells around a. The cell lists follow the
    # agents as they are pushed, so they always hold the current positions. Agent a's
    # candidates are taken once per row; only a and its candidates move within the row, and
    # a's candidates are taken again (those above the last one visited) if a itself moves
    # so far that a peer within ``gap`` could lie outside the cells they came from.
    n = x.shape[0]
    reach2 = limit * limit * (1.0 + 1e-9)
    # Cells at least 2·gap wide, so that a row is rarely taken again; at most about 2·√N per
    # axis: finer grids cost more to clear than they save.
    cell = max(2.0 * gap * 1.000001, side / min(1023.0, max(1.0, 2.0 * math.sqrt(n))))
    width = int(side / cell) + 1
    # int32 links: half the memory of int64, and the scans are bound by its latency.
    head = np.full(width * width, -1, np.int32)
    nxt = np.full(n, -1, np.int32)
    prv = np.full(n, -1, np.int32)
    home = np.empty(n, np.int32)
    for i in range(n):
        _push_front(i, _cell_of(x, i, cell, width), home, head, nxt, prv)
    out = np.empty(n, np.int64)
    # The last row (counted over the sweeps; -1: never) at which each agent moved or another
    # agent moved to within reach of it. Row a is settled without a look at its pairs if
    # nothing marked a since row a of the previous sweep: then a and every peer within reach
    # of it stand where they stood when that row found no pair to push, and nothing pushes now.
    dirty = np.full(n, -1, np.int64)
    for sweep in range(sweeps):
        pushed = False
        for a in range(n - 1):
            now = sweep * n + a
            if sweep and dirty[a] < now - n:
                continue
            if not _row_may_push(x, a, home, head, nxt, cell, width, reach2):
                continue
            count = _candidates_above(a, a, home, head, nxt, width, out)
            ax, ay = x[a, 0], x[a, 1]
            room = _room(x, a, home, cell, width, gap, side)
            k = 0
            while True:
                # Before each pair, and after the last one too: a peer above the last
                # candidate may have come within reach if a was pushed out of its cells.
                if max(abs(x[a, 0] - ax), abs(x[a, 1] - ay)) > room:
                    lo = out[k - 1] if k > 0 else a
                    count = _candidates_above(a, lo, home, head, nxt, width, out)
                    ax, ay = x[a, 0], x[a, 1]
                    room = _room(x, a, home, cell, width, gap, side)
                    k = 0
                    continue
                if k == count:
                    break
                b = out[k]
                if _may_push(x, a, b, reach2) and _push_pair(x, v, a, b, gap, limit, factor, side):
                    pushed = True
                    _relocate(x, a, cell, width, home, head, nxt, prv)
                    _relocate(x, b, cell, width, home, head, nxt, prv)
                    _mark_near(x, a, home, head, nxt, cell, width, reach2, dirty, now)
                    _mark_near(x, b, home, head, nxt, cell, width, reach2, dirty, now)
                k += 1
        if not pushed:
            return


@jit
def exclusion_sequential(pos, vel, gap, factor, side, sweeps, grid=None):  # pragma: no cover - compiled
    """The prototype's body exclusion on every copy, in place.

    Up to ``sweeps`` sweeps over the pairs ``a < b`` in index order; a pair closer than
    ``gap − 1e−6`` (and farther than 1e−9) is pushed apart along its normal by half the
    penetration each, both velocities are multiplied by ``factor``, both agents are clamped
    into the arena (no velocity change); a sweep without a push ends the loop.

    Args:
        pos: ``(E, N, 2)``, updated in place.
        vel: ``(E, N, 2)``, updated in place.
        side: The arena's side, finite and > 0 (the grid's cells are sized from it).
        grid: ``None`` scans every pair, anything else finds the near pairs in a cell grid
            (the same pushes in the same order; see :func:`~spin_envs.kernels.grid.grid_for`).
    """
    if not 0.0 < side < np.inf:
        raise ValueError("exclusion_sequential: side must be finite and > 0")
    n = pos.shape[1]
    if n < 2 or gap <= 0.0 or sweeps == 0:
        return
    limit = gap - PUSH_TOLERANCE
    for e in range(pos.shape[0]):
        if grid is None:
            _sequential_dense(pos[e], vel[e], gap, limit, factor, side, sweeps)
        else:
            _sequential_grid(pos[e], vel[e], gap, limit, factor, side, sweeps)
