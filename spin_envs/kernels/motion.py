"""Velocity update and wall bounce, and the vectorized (Jacobi) body exclusion."""

from __future__ import annotations

import math

import numpy as np

from spin_envs.kernels.grid import DENSE_MAX, build_grid, inline, jit, later_candidates


@inline
def _bounce(p, v, side, wall_bounce):  # pragma: no cover - compiled
    """One coordinate ``p`` outside ``[0, side]`` clamped onto the wall, its velocity ``v`` × ``wall_bounce``."""
    if p < 0.0 or p > side:
        return min(max(p, 0.0), side), v * wall_bounce
    return p, v


@jit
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
            x, vx = _bounce(pos[e, i, 0] + vx, vx, side, wall_bounce)
            y, vy = _bounce(pos[e, i, 1] + vy, vy, side, wall_bounce)
            pos[e, i, 0], pos[e, i, 1] = x, y
            vel[e, i, 0], vel[e, i, 1] = vx, vy


@inline
def _record_if_close(x, a, b, gap2, pairs, count):  # pragma: no cover - compiled
    """Append ``(a, b)`` to ``pairs`` if closer than ``√gap2``; returns the new count, -1 if ``pairs`` is full."""
    dx = x[a, 0] - x[b, 0]
    dy = x[a, 1] - x[b, 1]
    if dx * dx + dy * dy >= gap2:
        return count
    if count == pairs.shape[0]:
        return -1
    pairs[count, 0], pairs[count, 1] = a, b
    return count + 1


@jit
def _overlapping_pairs(x, gap, side, pairs):  # pragma: no cover - compiled
    """Pairs ``a < b`` closer than ``gap`` (strict) in index order into ``pairs`` ``(capacity, 2)``; returns the count or -1 if full."""
    n = x.shape[0]
    gap2 = gap * gap
    count = 0
    if n <= DENSE_MAX:
        for a in range(n - 1):
            for b in range(a + 1, n):
                count = _record_if_close(x, a, b, gap2, pairs, count)
                if count < 0:
                    return -1
        return count
    cx, cy, start, members, width = build_grid(x, gap, side)
    out = np.empty(n, np.int64)
    for a in range(n - 1):
        m = later_candidates(a, cx, cy, start, members, width, out)
        for k in range(m):
            count = _record_if_close(x, a, out[k], gap2, pairs, count)
            if count < 0:
                return -1
    return count


@jit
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
            px, vx = _bounce(x[i, 0] + shift[i, 0], vx, side, wall_bounce)
            py, vy = _bounce(x[i, 1] + shift[i, 1], vy, side, wall_bounce)
            x[i, 0], x[i, 1] = px, py
            v[i, 0], v[i, 1] = vx, vy


@jit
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
