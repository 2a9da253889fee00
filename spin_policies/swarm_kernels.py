"""Compiled kernels that let the classical baselines run at swarm scale (N up to 10,000 and beyond).

Each kernel computes exactly what a dense NumPy expression of the baselines computes, in
``O(N)`` memory instead of ``O(N²)``:

- :func:`inverse_square_sum`: CBBA's repulsion over *every* peer,
  ``Σ_{j≠i} (x_i − x_j) / max(d_ij, 1)²``; still ``O(N²)`` work (the paper's law is global),
  but in compiled code without the ``(N, N)`` arrays;
- :func:`lattice_owners`: the nearest agent of every point of a regular lattice (Lloyd's
  Voronoi cells), by blocks of lattice points and a uniform bucket grid of agents;
- :func:`bid_entropy`: the entropy of CBBA's bid distribution over ``S`` slots without the
  ``(N, S)`` matrix, rings that cannot contribute above ``1e−16`` of the mass left out.

The auctions' own kernels are in :mod:`spin_policies.auction_kernels`.

Distances are ``sqrt(dx·dx + dy·dy)`` in IEEE double without ``fastmath`` (the same bits as
``np.sqrt(np.einsum("nsk,nsk->ns", d, d))``), so that assignments decided on them are the
dense versions' own. Only :func:`inverse_square_sum` lets the compiler reorder its sums
(a vectorised reduction; it differs from NumPy's order by rounding, ``~1e−15`` relative).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_jit = numba.njit(cache=True, nogil=True)
# Reassociation only: lets LLVM vectorise the inner sums of the all-pairs repulsion.
_jit_sum = numba.njit(cache=True, nogil=True, fastmath={"reassoc", "nsz"})

#: A ring of slots is left out of the bid entropy when its share of the mass is below this.
ENTROPY_CUTOFF = 1e-16


# ------------------------------------------------------------------ repulsion
@_jit_sum
def inverse_square_sum(xs, ys):  # pragma: no cover - compiled
    """``Σ_{j≠i} (x_i − x_j) / max(d_ij², 1)`` for every agent: ``(N, 2)``.

    Args:
        xs: ``(N,)`` x coordinates (contiguous).
        ys: ``(N,)`` y coordinates.
    """
    n = xs.shape[0]
    out = np.zeros((n, 2))
    for i in range(n):
        xi, yi = xs[i], ys[i]
        ax, ay = 0.0, 0.0
        for j in range(n):  # j == i adds 0 · 1
            dx = xi - xs[j]
            dy = yi - ys[j]
            w = 1.0 / max(dx * dx + dy * dy, 1.0)
            ax += dx * w
            ay += dy * w
        out[i, 0] = ax
        out[i, 1] = ay
    return out


# ------------------------------------------------------------------ Lloyd's lattice
@_jit
def _bucket_grid(xs, ys, x0, y0, h, b):  # pragma: no cover - compiled
    """Agents sorted by bucket of a ``b × b`` grid of side ``h`` from ``(x0, y0)``: ``(start (b²+1,), order (N,))``."""
    n = xs.shape[0]
    cell = np.empty(n, dtype=np.int64)
    count = np.zeros(b * b + 1, dtype=np.int64)
    for i in range(n):
        cx = min(int((xs[i] - x0) / h), b - 1)
        cy = min(int((ys[i] - y0) / h), b - 1)
        cell[i] = cx * b + cy
        count[cell[i] + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):  # stable: agents of a bucket stay in index order
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return start, order


@_jit
def _nearest_distance(cx, cy, xs, ys, start, order, x0, y0, h, b):  # pragma: no cover - compiled
    """Distance from ``(cx, cy)`` (inside the grid) to its nearest agent, by rings of buckets."""
    bx = min(int((cx - x0) / h), b - 1)
    by = min(int((cy - y0) / h), b - 1)
    best = np.inf
    for q in range(b):
        for gx in range(max(bx - q, 0), min(bx + q, b - 1) + 1):
            edge = gx == bx - q or gx == bx + q
            gy = max(by - q, 0)
            while gy <= min(by + q, b - 1):
                cell = gx * b + gy
                for k in range(start[cell], start[cell + 1]):
                    a = order[k]
                    dx = cx - xs[a]
                    dy = cy - ys[a]
                    best = min(best, dx * dx + dy * dy)
                # Inside a column that is not on the ring's edge, only its two ends are on the ring.
                gy = gy + 1 if edge or gy == min(by + q, b - 1) else min(by + q, b - 1)
        # Every bucket beyond ring q is at least q·h away from the point.
        if best < np.inf and math.sqrt(best) <= q * h:
            break
    return math.sqrt(best)


@_jit
def lattice_owners(xs, ys, axis, block):  # pragma: no cover - compiled
    """Nearest agent of every lattice point ``(axis[ix], axis[iy])``, point index ``ix·G + iy``: ``(G²,)``.

    The lattice is cut into blocks of ``block × block`` points. For a block of centre ``c``
    and half-diagonal ``δ``, every point's nearest agent lies within ``d(c) + 2δ`` of ``c``
    (``d(c)``: the distance from ``c`` to its nearest agent), so only the agents of the
    buckets that disc touches are compared. Ties go to the lower agent index.

    Args:
        xs: ``(N,)`` agent x coordinates, ``N >= 1``.
        ys: ``(N,)`` agent y coordinates.
        axis: ``(G,)`` increasing lattice coordinates (the same on both axes).
        block: Lattice points per block side.
    """
    n, g = xs.shape[0], axis.shape[0]
    x0 = min(xs.min(), axis[0])
    y0 = min(ys.min(), axis[0])
    span = max(max(xs.max(), axis[-1]) - x0, max(ys.max(), axis[-1]) - y0, 1e-9)
    b = max(1, int(math.sqrt(n)))
    h = span / b * (1.0 + 1e-12)  # the last agent falls inside the last bucket
    start, order = _bucket_grid(xs, ys, x0, y0, h, b)
    owner = np.empty(g * g, dtype=np.int64)
    cand = np.empty(n, dtype=np.int64)
    for ix0 in range(0, g, block):
        ix1 = min(ix0 + block, g) - 1
        for iy0 in range(0, g, block):
            iy1 = min(iy0 + block, g) - 1
            cx = 0.5 * (axis[ix0] + axis[ix1])
            cy = 0.5 * (axis[iy0] + axis[iy1])
            half = 0.5 * math.sqrt((axis[ix1] - axis[ix0]) ** 2 + (axis[iy1] - axis[iy0]) ** 2)
            reach = (_nearest_distance(cx, cy, xs, ys, start, order, x0, y0, h, b) + 2.0 * half) * (1 + 1e-9) + 1e-9
            m = 0
            for gx in range(max(int((cx - reach - x0) / h), 0), min(int((cx + reach - x0) / h), b - 1) + 1):
                for gy in range(max(int((cy - reach - y0) / h), 0), min(int((cy + reach - y0) / h), b - 1) + 1):
                    cell = gx * b + gy
                    for k in range(start[cell], start[cell + 1]):
                        a = order[k]
                        if (cx - xs[a]) ** 2 + (cy - ys[a]) ** 2 <= reach * reach:
                            cand[m] = a
                            m += 1
            for ix in range(ix0, ix1 + 1):
                px = axis[ix]
                for iy in range(iy0, iy1 + 1):
                    py = axis[iy]
                    best, who = np.inf, n
                    for k in range(m):
                        a = cand[k]
                        dx = px - xs[a]
                        dy = py - ys[a]
                        d2 = dx * dx + dy * dy
                        if d2 < best or (d2 == best and a < who):
                            best, who = d2, a
                    owner[ix * g + iy] = who
    return owner


# ------------------------------------------------------------------ CBBA's bid entropy
@_jit
def bid_entropy(x, slots, centres, count, radius, pin):  # pragma: no cover - compiled
    """Entropy (nats) of ``[(1 − pin)·softmax(−‖x_i − s_j‖)_j, pin]`` for every agent: ``(N,)``.

    Slots ``m·count … (m+1)·count − 1`` lie on a ring of ``radius`` around ``centres[m]``; a
    ring whose nearest slot is so much farther than the agent's nearest that its slots'
    share of the softmax is below :data:`ENTROPY_CUTOFF` is left out.

    Args:
        x: ``(N, 2)`` agent positions.
        slots: ``(M·count, 2)`` slot positions.
        centres: ``(M, 2)`` ring centres.
        count: Slots per ring.
        radius: Ring radius.
        pin: Mass of the pin entry, in ``[0, 1)``.
    """
    n, m = x.shape[0], centres.shape[0]
    out = np.empty(n)
    d = np.empty(slots.shape[0])
    low = np.empty(m)
    base = -pin * math.log(pin) if pin > 0 else 0.0
    base -= (1.0 - pin) * math.log(1.0 - pin)
    skip_log = math.log(ENTROPY_CUTOFF / (m * count))
    for i in range(n):
        top = np.inf
        for r in range(m):
            rho = math.sqrt((x[i, 0] - centres[r, 0]) ** 2 + (x[i, 1] - centres[r, 1]) ** 2)
            slack = 1e-9 * (1.0 + rho + radius)
            low[r] = max(rho - radius - slack, 0.0)
            top = min(top, rho + radius + slack)
        nearest = np.inf
        for r in range(m):
            if top - low[r] < skip_log:  # the whole ring weighs less than the cutoff
                continue
            for j in range(r * count, (r + 1) * count):
                dx = x[i, 0] - slots[j, 0]
                dy = x[i, 1] - slots[j, 1]
                d[j] = math.sqrt(dx * dx + dy * dy)
                nearest = min(nearest, d[j])
        mass, moment = 0.0, 0.0
        for r in range(m):
            if top - low[r] < skip_log:
                continue
            for j in range(r * count, (r + 1) * count):
                z = nearest - d[j]
                e = math.exp(z)
                mass += e
                moment += z * e
        out[i] = base + (1.0 - pin) * (math.log(mass) - moment / mass)
    return out
