"""Compiled kernels of the world core: one call advances every copy of a batched world.

Every kernel takes stacked arrays with a leading copy axis ``E`` — positions and velocities
``(E, N, 2)`` float64, actions ``(E, N, 5)`` float64 — and loops over copies and agents in
compiled code (numba, no ``fastmath``: the arithmetic is IEEE double, in the same order as
the plain Python loops in ``tests/envs``, so results are reproducible bit for bit).

Neighbourhoods: small swarms (``N <= DENSE_MAX``) scan every pair; larger ones bin agents
into a uniform grid of cells at least one query radius wide (a counting sort, linear in
``N``) and scan the 3 × 3 cells around each agent. Both give the same result: every
neighbour search breaks ties by agent index.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Up to this many agents a copy scans all pairs; above it, a grid of cells.
DENSE_MAX = 64

#: The prototype's rounding slack: a just-separated pair (4 − 1e−15) is not pushed again.
PUSH_TOLERANCE = 1e-6

_jit = numba.njit(cache=True, nogil=True)
#: Small helpers of the inner loops are inlined at numba's level, not left to LLVM.
_inline = numba.njit(cache=True, nogil=True, inline="always")


# ------------------------------------------------------------------ dynamics
@_jit
def integrate(pos, vel, act, retention, gain, max_speed, side, wall_bounce):  # pragma: no cover - compiled
    """Velocity update, speed cap, move and wall bounce, in place.

    Args:
        pos: ``(E, N, 2)`` positions, updated in place.
        vel: ``(E, N, 2)`` velocities, updated in place.
        act: ``(E, N, 5)`` actions ``[hold, left, right, down, up]``.
    """
    cap2 = max_speed * max_speed
    for e in range(pos.shape[0]):
        for i in range(pos.shape[1]):
            vx = retention * vel[e, i, 0] + gain * (act[e, i, 2] - act[e, i, 1])
            vy = retention * vel[e, i, 1] + gain * (act[e, i, 4] - act[e, i, 3])
            speed2 = vx * vx + vy * vy
            if speed2 > cap2:
                f = max_speed / math.sqrt(speed2)
                vx *= f
                vy *= f
            x = pos[e, i, 0] + vx
            y = pos[e, i, 1] + vy
            if x < 0.0 or x > side:
                x = min(max(x, 0.0), side)
                vx *= wall_bounce
            if y < 0.0 or y > side:
                y = min(max(y, 0.0), side)
                vy *= wall_bounce
            pos[e, i, 0], pos[e, i, 1] = x, y
            vel[e, i, 0], vel[e, i, 1] = vx, vy


# ---------------------------------------------------------------------- grid
@_jit
def _build_grid(p, cell, side):  # pragma: no cover - compiled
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


@_inline
def _insert_sorted(out, count, b):  # pragma: no cover - compiled
    """Insert ``b`` into the ascending ``out[:count]``; returns the new count. Insertion sort:
    a handful of candidates, so cheaper than a sort call."""
    q = count
    while q > 0 and out[q - 1] > b:
        out[q] = out[q - 1]
        q -= 1
    out[q] = b
    return count + 1


@_inline
def _later_candidates(a, cx, cy, start, members, width, out):  # pragma: no cover - compiled
    """Agents ``b > a`` in the 3 × 3 cells around agent ``a``'s cell, ascending, into ``out``; returns the count."""
    count = 0
    for gx in range(max(cx[a] - 1, 0), min(cx[a] + 2, width)):
        for gy in range(max(cy[a] - 1, 0), min(cy[a] + 2, width)):
            c = gx * width + gy
            for k in range(start[c], start[c + 1]):
                b = members[k]
                if b > a:
                    count = _insert_sorted(out, count, b)
    return count


# ----------------------------------------------------- sequential exclusion
@_jit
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


@_inline
def _may_push(x, a, b, reach2):  # pragma: no cover - compiled
    # A cheap squared-distance test first: ``hypot`` costs ~30× more, and a pair whose d²
    # clears ``limit²`` by a relative 1e−9 is beyond ``limit`` whatever the rounding.
    dx = x[a, 0] - x[b, 0]
    dy = x[a, 1] - x[b, 1]
    return dx * dx + dy * dy < reach2


@_jit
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


@_inline
def _cell_of(x, i, cell, width):  # pragma: no cover - compiled
    gx = min(max(int(x[i, 0] / cell), 0), width - 1)
    gy = min(max(int(x[i, 1] / cell), 0), width - 1)
    return gx * width + gy


@_inline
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
    home[i] = c
    prv[i] = -1
    nxt[i] = head[c]
    if head[c] >= 0:
        prv[head[c]] = i
    head[c] = i


@_inline
def _candidates_above(a, lo, home, head, nxt, width, out):  # pragma: no cover - compiled
    """Agents ``b > lo`` in the 3 × 3 cells around agent ``a``'s cell, ascending, into ``out``; returns the count."""
    count = 0
    gx, gy = home[a] // width, home[a] % width
    for cx in range(max(gx - 1, 0), min(gx + 2, width)):
        for cy in range(max(gy - 1, 0), min(gy + 2, width)):
            b = head[cx * width + cy]
            while b >= 0:
                if b > lo:
                    count = _insert_sorted(out, count, b)
                b = nxt[b]
    return count


@_inline
def _row_may_push(x, a, home, head, nxt, width, reach2):  # pragma: no cover - compiled
    """Whether any agent ``b > a`` in the 3 × 3 cells around ``a`` is within reach of it now.

    Most rows push nothing; then no position changes within the row and the order of its
    pairs does not matter, so this unordered, branch-light scan settles the row.
    """
    hit = False
    gx, gy = home[a] // width, home[a] % width
    for cx in range(max(gx - 1, 0), min(gx + 2, width)):
        for cy in range(max(gy - 1, 0), min(gy + 2, width)):
            b = head[cx * width + cy]
            while b >= 0:
                hit |= (b > a) & _may_push(x, a, b, reach2)
                b = nxt[b]
    return hit


@_inline
def _quiet_since(moved, c, width, then):  # pragma: no cover - compiled
    """Whether no agent has moved into cell ``c`` or its 8 neighbours at row ``then`` or later."""
    gx, gy = c // width, c % width
    latest = -1
    for cx in range(max(gx - 1, 0), min(gx + 2, width)):
        for cy in range(max(gy - 1, 0), min(gy + 2, width)):
            latest = max(latest, moved[cx * width + cy])
    return latest < then


@_inline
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
    # Less the query radius, and a hair for the rounding of ``x / cell`` at cell borders.
    return room - gap - 1e-9 * (cell + side)


@_jit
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
    head = np.full(width * width, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    prv = np.full(n, -1, np.int64)
    home = np.empty(n, np.int64)
    for i in range(n):
        c = _cell_of(x, i, cell, width)
        home[i] = c
        nxt[i] = head[c]
        if head[c] >= 0:
            prv[head[c]] = i
        head[c] = i
    out = np.empty(n, np.int64)
    # When an agent last moved into each cell (the row number, counted over the sweeps; -1:
    # never). Row a is settled without a look at its pairs if nothing in its 3 × 3 cells has
    # moved since row a of the previous sweep: then a and every peer within reach of it
    # stand where they stood when that row found no pair to push, and nothing pushes now.
    moved = np.full(width * width, -1, np.int64)
    for sweep in range(sweeps):
        pushed = False
        for a in range(n - 1):
            now = sweep * n + a
            if sweep and _quiet_since(moved, home[a], width, now - n):
                continue
            if not _row_may_push(x, a, home, head, nxt, width, reach2):
                continue
            count = _candidates_above(a, a, home, head, nxt, width, out)
            ax, ay = x[a, 0], x[a, 1]
            room = _room(x, a, home, cell, width, gap, side)
            k = 0
            while k < count:
                if max(abs(x[a, 0] - ax), abs(x[a, 1] - ay)) > room:
                    lo = out[k - 1] if k > 0 else a
                    count = _candidates_above(a, lo, home, head, nxt, width, out)
                    ax, ay = x[a, 0], x[a, 1]
                    room = _room(x, a, home, cell, width, gap, side)
                    k = 0
                    continue
                b = out[k]
                if _may_push(x, a, b, reach2) and _push_pair(x, v, a, b, gap, limit, factor, side):
                    pushed = True
                    _relocate(x, a, cell, width, home, head, nxt, prv)
                    _relocate(x, b, cell, width, home, head, nxt, prv)
                    moved[home[a]] = moved[home[b]] = now
                k += 1
        if not pushed:
            return


@_jit
def exclusion_sequential(pos, vel, gap, factor, side, sweeps):  # pragma: no cover - compiled
    """The prototype's body exclusion on every copy, in place.

    Up to ``sweeps`` sweeps over the pairs ``a < b`` in index order; a pair closer than
    ``gap − 1e−6`` (and farther than 1e−9) is pushed apart along its normal by half the
    penetration each, both velocities are multiplied by ``factor``, both agents are clamped
    into the arena (no velocity change); a sweep without a push ends the loop.

    Args:
        pos: ``(E, N, 2)``, updated in place.
        vel: ``(E, N, 2)``, updated in place.
    """
    n = pos.shape[1]
    if n < 2 or gap <= 0.0 or sweeps == 0:
        return
    limit = gap - PUSH_TOLERANCE
    for e in range(pos.shape[0]):
        if n <= DENSE_MAX:
            _sequential_dense(pos[e], vel[e], gap, limit, factor, side, sweeps)
        else:
            _sequential_grid(pos[e], vel[e], gap, limit, factor, side, sweeps)


# ----------------------------------------------------- vectorized exclusion
@_jit
def _overlapping_pairs(x, gap, side, pairs):  # pragma: no cover - compiled
    """Pairs ``a < b`` closer than ``gap`` (strict) in index order into ``pairs`` ``(capacity, 2)``; returns the count or -1 if full."""
    n = x.shape[0]
    gap2 = gap * gap
    count = 0
    if n <= DENSE_MAX:
        for a in range(n - 1):
            for b in range(a + 1, n):
                dx = x[a, 0] - x[b, 0]
                dy = x[a, 1] - x[b, 1]
                if dx * dx + dy * dy < gap2:
                    if count == pairs.shape[0]:
                        return -1
                    pairs[count, 0], pairs[count, 1] = a, b
                    count += 1
        return count
    cx, cy, start, members, width = _build_grid(x, gap, side)
    out = np.empty(n, np.int64)
    for a in range(n - 1):
        m = _later_candidates(a, cx, cy, start, members, width, out)
        for k in range(m):
            b = out[k]
            dx = x[a, 0] - x[b, 0]
            dy = x[a, 1] - x[b, 1]
            if dx * dx + dy * dy < gap2:
                if count == pairs.shape[0]:
                    return -1
                pairs[count, 0], pairs[count, 1] = a, b
                count += 1
    return count


@_jit
def _jacobi_copy(x, v, gap, factor, side, wall_bounce, sweeps):  # pragma: no cover - compiled
    n = x.shape[0]
    pairs = np.empty((4 * n, 2), np.int64)
    shift = np.empty((n, 2))
    count_of = np.empty(n, np.int64)
    for _ in range(sweeps):
        m = _overlapping_pairs(x, gap, side, pairs)
        while m < 0:
            pairs = np.empty((2 * pairs.shape[0], 2), np.int64)
            m = _overlapping_pairs(x, gap, side, pairs)
        if m == 0:
            return
        push = np.empty((m, 2))
        for k in range(m):
            a, b = pairs[k, 0], pairs[k, 1]
            dx = x[a, 0] - x[b, 0]
            dy = x[a, 1] - x[b, 1]
            dist = math.sqrt(dx * dx + dy * dy)
            half = 0.5 * (gap - dist)
            if dist > 1e-12:
                push[k, 0] = dx / dist * half
                push[k, 1] = dy / dist * half
            else:  # coincident centres: the lower index goes left
                push[k, 0] = -1.0 * half
                push[k, 1] = 0.0 * half
        # Pushes accumulate in pair order, first as the lower member, then as the higher.
        shift[:] = 0.0
        count_of[:] = 0
        for k in range(m):
            a = pairs[k, 0]
            shift[a, 0] += push[k, 0]
            shift[a, 1] += push[k, 1]
            count_of[a] += 1
        for k in range(m):
            b = pairs[k, 1]
            shift[b, 0] += -push[k, 0]
            shift[b, 1] += -push[k, 1]
            count_of[b] += 1
        for i in range(n):
            f = math.pow(factor, float(count_of[i]))
            vx = v[i, 0] * f
            vy = v[i, 1] * f
            px = x[i, 0] + shift[i, 0]
            py = x[i, 1] + shift[i, 1]
            if px < 0.0 or px > side:
                px = min(max(px, 0.0), side)
                vx *= wall_bounce
            if py < 0.0 or py > side:
                py = min(max(py, 0.0), side)
                vy *= wall_bounce
            x[i, 0], x[i, 1] = px, py
            v[i, 0], v[i, 1] = vx, vy


@_jit
def exclusion_vectorized(pos, vel, gap, factor, side, wall_bounce, sweeps):  # pragma: no cover - compiled
    """Jacobi body exclusion on every copy, in place: up to ``sweeps`` sweeps.

    Each sweep finds every pair closer than ``gap`` on the current positions and pushes both
    members apart along the pair normal by half the penetration (the pushes of one sweep are
    summed: for each agent, first over the pairs where it is the lower index, then over those
    where it is the higher, each in pair index order); a member's velocity is multiplied by
    ``factor`` once per pair it is in; then agents are clamped into the arena as the wall
    bounce does. Coincident centres are separated along +x (lower index to the left).
    """
    if pos.shape[1] < 2 or gap <= 0.0 or sweeps == 0:
        return
    for e in range(pos.shape[0]):
        _jacobi_copy(pos[e], vel[e], gap, factor, side, wall_bounce, sweeps)


# --------------------------------------------------------------- observations
@_inline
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


@_inline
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


@_inline
def _rank(d2s, js, count, a):  # pragma: no cover - compiled
    """Rank of candidate ``a`` by ``(d², index)`` among ``count`` candidates: branch-free, cheaper than sorting a handful."""
    da, ja = d2s[a], js[a]
    rank = 0
    for b in range(count):
        rank += (d2s[b] < da) | ((d2s[b] == da) & (js[b] < ja))
    return rank


@_inline
def _gather(p, i, r2, d2s, js, cx, cy, start, members, width, sorted_xy):  # pragma: no cover - compiled
    """Peers of agent ``i`` within ``√r2``: every agent for a small copy (``width == 0``), else the grid's 3 × 3 cells."""
    if width == 0:
        return _gather_dense(p, i, r2, d2s, js)
    return _gather_grid(p, i, r2, d2s, js, cx, cy, start, members, width, sorted_xy)


@_jit
def _grid_or_none(p, radius, side):  # pragma: no cover - compiled
    """The cell grid of a large copy with its positions in cell order ``(N, 2)``, or an empty one
    (``width == 0``) when every pair is scanned."""
    if p.shape[0] <= DENSE_MAX:
        empty = np.empty(0, np.int64)
        return empty, empty, empty, empty, 0, np.empty((0, 2))
    cx, cy, start, members, width = _build_grid(p, radius, side)
    # Positions in cell order, so that the scan of a row of cells reads memory in sequence.
    sorted_xy = np.empty((p.shape[0], 2))
    for q in range(p.shape[0]):
        sorted_xy[q, 0] = p[members[q], 0]
        sorted_xy[q, 1] = p[members[q], 1]
    return cx, cy, start, members, width, sorted_xy


@_jit
def nearest_peers(pos, radius, k, side, index, mask):  # pragma: no cover - compiled
    """The ``k`` nearest peers of every agent within ``radius`` (inclusive), nearest first, ties by index.

    Args:
        pos: ``(E, N, 2)`` positions.
        index: ``(E, N, k)`` int64 output, peer indices (0 in empty slots).
        mask: ``(E, N, k)`` bool output, True where the slot holds a peer.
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
        cx, cy, start, members, width, sorted_xy = _grid_or_none(p, radius, side)
        for i in range(n):
            count = _gather(p, i, r2, d2s, js, cx, cy, start, members, width, sorted_xy)
            for a in range(count):
                rank = _rank(d2s, js, count, a)
                if rank < k:
                    index[e, i, rank] = js[a]
                    mask[e, i, rank] = True


@_jit
def observe(pos, vel, tgt, radius, k, side, obs):  # pragma: no cover - compiled
    """Write observations ``(E, N, 4 + 2M + 3k)`` float32 of every copy.

    Layout per agent: own position (2), own velocity (2), targets relative to the agent
    (2M), relative positions of the ``k`` nearest peers within ``radius`` (inclusive;
    nearest first, ties by index; zero in empty slots) (2k), peer mask (k).
    """
    n, m = pos.shape[1], tgt.shape[1]
    t_end = 4 + 2 * m
    r2 = radius * radius
    d2s = np.empty(n + 1)  # a spare slot for the branch-free gather
    js = np.empty(n + 1, np.int64)
    for e in range(pos.shape[0]):
        p = pos[e]
        cx, cy, start, members, width, sorted_xy = _grid_or_none(p, radius, side)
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
            count = _gather(p, i, r2, d2s, js, cx, cy, start, members, width, sorted_xy)
            for a in range(count):
                rank = _rank(d2s, js, count, a)
                if rank < k:
                    j = js[a]
                    row[t_end + 2 * rank] = p[j, 0] - x
                    row[t_end + 2 * rank + 1] = p[j, 1] - y
                    row[t_end + 2 * k + rank] = 1.0


# --------------------------------------------------------- targets, actions
@_jit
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


@_jit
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


# ------------------------------------------------------------------ lattices
@_jit
def _nearest_two(points, pos, first, second, owner):  # pragma: no cover - compiled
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


def nearest_two(points: FloatArray, positions: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Squared distances from each point to its nearest and second-nearest agent, and the nearest's index.

    Args:
        points: ``(P, 2)`` query points.
        positions: ``(E, N, 2)`` agents.

    Returns:
        ``(first, second, owner)``, each ``(E, P)``; ties go to the lower agent index;
        ``second`` is ``inf`` for a single agent.
    """
    e, p = positions.shape[0], points.shape[0]
    first, second = np.empty((e, p)), np.empty((e, p))
    owner = np.empty((e, p), np.int64)
    _nearest_two(
        np.ascontiguousarray(points, dtype=np.float64),
        np.ascontiguousarray(positions, dtype=np.float64),
        first,
        second,
        owner,
    )
    return first, second, owner


# ------------------------------------------------------------- stress noise
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@_jit
def _mix(z):  # pragma: no cover - compiled
    # SplitMix64's finaliser: a bijection on 64-bit words that scrambles every input bit.
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@_jit
def _uniform(key, counter, item):  # pragma: no cover - compiled
    """A uniform draw in ``(0, 1)`` that depends only on ``(key, counter, item)``."""
    z = _mix(key ^ _mix(counter * _GOLDEN + np.uint64(item)))
    return (float(z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@_jit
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
                    u1 = _uniform(key, counter, item)
                    u2 = _uniform(key, counter, item + 1)
                    z = math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
                    value = np.float32(float(obs[e, i, q]) + level * z)
                    obs[e, i, q] = min(max(value, low[q]), high[q])
                elif _uniform(key, counter, item) < level:
                    obs[e, i, q] = 0.0
