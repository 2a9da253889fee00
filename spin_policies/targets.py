"""Goal assignment shared by SPIN and the classical baselines (docs/spin.md, docs/baselines.md).

Three geometric rules turn the scenario's targets into one goal point per agent;
:func:`assign_goals` picks the rule from what the targets are (``Scenario.target_kind``):

* :func:`tracking_ring`: agent ``i`` holds the slot ``target + r·(cos 2πi/N, sin 2πi/N)``.
* :func:`ring_slots_multigoal`: every agent goes to its nearest goal ``g``; among the
  agents of ``g`` (in agent-index order) agent ``i`` has rank ``r`` of ``n_g`` and takes
  ``g + r_ring·(cos 2πr/n_g, sin 2πr/n_g)``.
* :func:`ranked_anchor_goals`: anchors are ranked by their coverage gap (distance to
  the nearest agent, largest first, ties to the lower anchor index) and agent ``i``
  takes ranked anchor ``i mod M``.

Points to follow (``"target"``) and points to split over (``"goal"``) take ring slots
(with one point, the ring around it); anchors of a coverage task take the ranking.

**Per-agent target estimates.** Every agent reads the targets from its own
observation, so a policy holds ``(N, M, 2)`` estimates (``JointView.targets``); with
clean observations they agree up to float32 rounding, under noise or dropout they do
not. Each rule therefore accepts either shared targets ``(M, 2)`` or per-agent
estimates ``(N, M, 2)``. With estimates, the *combinatorial* part of the rule (which
goal, which rank, which anchor) is decided on the consensus (the element-wise median
over agents, :func:`consensus`), because a rank or a ranking is only meaningful if all
agents agree on it; the *geometric* part (where the goal point is) uses each agent's
own estimate of its chosen target, so noise on one agent's view moves only that
agent's goal. All functions are vectorised over agents; the agent–goal distance
matrices are ``N×M`` with ``M`` small.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Above this many agents the anchors' nearest-agent distances use a KD-tree.
DENSE_MAX = 128


def consensus(targets: FloatArray) -> FloatArray:
    """Shared targets ``(M, 2)`` from shared ``(M, 2)`` or per-agent ``(N, M, 2)`` targets.

    The consensus of per-agent estimates is their element-wise median over agents
    (robust to the outliers that coordinate dropout produces).
    """
    t = np.asarray(targets, dtype=np.float64)
    if t.ndim == 2:
        return t
    if t.ndim == 3:
        return _median_over_agents(t)
    raise ValueError(f"targets has shape {t.shape}: expected (M, 2) or (N, M, 2)")


@numba.njit(cache=True, nogil=True)
def _median_over_agents(t: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """``np.median(t, axis=0)`` of finite ``(N, M, 2)`` estimates ``→ (M, 2)``, compiled; bit for
    bit but for the sign of a zero (``-0.0 == 0.0`` to a selection).

    The same order statistics (a selection in each column) and the same mean of the two
    middle values (``(a + b)·0.5`` rounds exactly like ``np.mean`` of two numbers): at the
    swarm sizes SPIN runs every step, ``np.median``'s own bookkeeping costs more than the work.
    """
    n, m, c = t.shape
    half = n // 2
    column = np.empty(n)
    out = np.empty((m, c))
    for j in range(m):
        for k in range(c):
            for i in range(n):
                column[i] = t[i, j, k]
            upper = select_kth(column, half)
            if n % 2:
                out[j, k] = upper
            else:  # the other middle value: the largest of the lower half, which select_kth left below
                out[j, k] = (column[:half].max() + upper) * 0.5
    return out


@numba.njit(cache=True, nogil=True)
def select_kth(values: FloatArray, kth: int) -> float:  # pragma: no cover - compiled
    """The ``kth`` smallest of ``values`` (0-based; Hoare's selection, in place).

    Afterwards ``values[:kth]`` holds the ``kth`` smallest, as after ``np.partition``.
    numba's own ``np.partition`` costs ~5 µs a call, more than the whole stage at N = 10.
    """
    lo, hi = 0, len(values) - 1
    while lo < hi:
        pivot = values[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while values[i] < pivot:
                i += 1
            while values[j] > pivot:
                j -= 1
            if i <= j:
                values[i], values[j] = values[j], values[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            break
    return values[kth]


def _own_estimate(targets: FloatArray, index: IntArray) -> FloatArray:
    """Agent ``i``'s estimate of target ``index[i]``: ``(N, 2)``."""
    if targets.ndim == 2:
        return targets[index]
    return targets[np.arange(len(index)), index]


def _check_inputs(positions: FloatArray, targets: FloatArray, name: str) -> tuple[FloatArray, FloatArray]:
    x = np.asarray(positions, dtype=np.float64)
    t = np.asarray(targets, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"positions has shape {x.shape}: expected (N, 2)")
    if t.ndim == 2 and t.shape[1] == 2 and len(t) >= 1:
        return x, t
    if t.ndim == 3 and t.shape[0] == len(x) and t.shape[2] == 2 and t.shape[1] >= 1:
        return x, t
    raise ValueError(f"{name} has shape {t.shape}: expected (M, 2) or (N={len(x)}, M, 2) with M >= 1")


def anchor_ranking(positions: FloatArray, anchors: FloatArray) -> IntArray:
    """Anchor indices ``(M,)`` ordered by coverage gap, largest first.

    The gap of an anchor is the distance from it to its nearest agent; ties keep
    the lower anchor index first (a stable sort).

    Args:
        positions: ``(N, 2)`` agent positions.
        anchors: ``(M, 2)`` shared anchors.

    Raises:
        ValueError: naming the input whose shape is wrong.
    """
    x, a = _check_inputs(positions, anchors, "anchors")
    if a.ndim != 2:
        raise ValueError(f"anchors has shape {a.shape}: expected (M, 2) with M >= 1")
    if len(x) > DENSE_MAX:
        gap, _ = cKDTree(x).query(a, k=1)
        return np.argsort(-gap, kind="stable")
    return _dense_anchor_ranking(np.ascontiguousarray(x), np.ascontiguousarray(a))


@numba.njit(cache=True, nogil=True)
def _dense_anchor_ranking(x: FloatArray, anchors: FloatArray) -> IntArray:  # pragma: no cover - compiled
    """:func:`anchor_ranking` from all anchor–agent distances ``√(dx² + dy²)`` (N ≤ DENSE_MAX)."""
    gap = np.empty(len(anchors))
    for j in range(len(anchors)):
        best = np.inf
        for i in range(len(x)):
            dx, dy = anchors[j, 0] - x[i, 0], anchors[j, 1] - x[i, 1]
            best = min(best, math.sqrt(dx * dx + dy * dy))
        gap[j] = best
    return stable_argsort(-gap)


@numba.njit(cache=True, nogil=True)
def stable_argsort(keys: FloatArray) -> IntArray:  # pragma: no cover - compiled
    """``np.argsort(keys, kind="stable")`` of a short ``(M,)`` array, by insertion: ``(M,)`` int64.

    Ascending, equal keys in index order, NaN last (as numpy sorts them). numba's own stable
    sort (a mergesort) takes seconds to compile, more than a whole run of small swarms spends
    sorting a handful of anchors.
    """
    order = np.empty(len(keys), np.int64)
    for j in range(len(keys)):
        key = keys[j]
        q = j
        # Move the earlier entries with a larger key (or a NaN, when this key is not one) right.
        while q > 0 and (keys[order[q - 1]] > key or (math.isnan(keys[order[q - 1]]) and not math.isnan(key))):
            order[q] = order[q - 1]
            q -= 1
        order[q] = j
    return order


def ranked_anchor_indices(positions: FloatArray, anchors: FloatArray) -> IntArray:
    """The anchor index ``(N,)`` each agent takes: ranked anchor ``i mod M``."""
    return _ranked_anchor_indices(*_check_inputs(positions, anchors, "anchors"))


def _ranked_anchor_indices(x: FloatArray, a: FloatArray) -> IntArray:
    order = anchor_ranking(x, consensus(a))
    return order[np.arange(len(x)) % len(order)]


@numba.njit(cache=True, nogil=True)
def _dense_ranked_goals(x: FloatArray, estimates: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """:func:`ranked_anchor_goals` for ``(N, M, 2)`` estimates and N ≤ DENSE_MAX in one call
    (the consensus, its ranking and each agent's own estimate; at N = 10 a dozen array calls
    cost more than the work)."""
    order = _dense_anchor_ranking(x, _median_over_agents(estimates))
    out = np.empty((len(x), 2))
    for i in range(len(x)):
        j = order[i % len(order)]
        out[i, 0], out[i, 1] = estimates[i, j, 0], estimates[i, j, 1]
    return out


def ranked_anchor_goals(positions: FloatArray, anchors: FloatArray) -> FloatArray:
    """Coverage goals ``(N, 2)``: agent ``i`` takes the ranked anchor ``i mod M``.

    Args:
        positions: ``(N, 2)`` agent positions (the broadcast positions).
        anchors: ``(M, 2)`` shared anchors or ``(N, M, 2)`` per-agent estimates
            (ranked on their consensus, each agent's goal from its own estimate).

    Returns:
        goals: ``(N, 2)``.
    """
    x, a = _check_inputs(positions, anchors, "anchors")
    if a.ndim == 3 and len(x) <= DENSE_MAX:
        return _dense_ranked_goals(np.ascontiguousarray(x), np.ascontiguousarray(a))
    return _own_estimate(a, _ranked_anchor_indices(x, a))


def nearest_goal_ranks(positions: FloatArray, goals: FloatArray) -> tuple[IntArray, IntArray, IntArray]:
    """Nearest goal, rank within it and head-count, for every agent.

    Args:
        positions: ``(N, 2)``.
        goals: ``(M, 2)`` shared goals (ties in distance go to the lower goal index).

    Returns:
        nearest: ``(N,)`` goal index ``g_i``.
        rank: ``(N,)`` rank ``r_i`` of agent ``i`` among the agents of ``g_i``, by agent index.
        count: ``(N,)`` head-count ``n_{g_i}``.
    """
    dx = positions[:, 0:1] - goals[:, 0]  # (N, M)
    dy = positions[:, 1:2] - goals[:, 1]
    nearest = (dx * dx + dy * dy).argmin(axis=1)
    order = np.argsort(nearest, kind="stable")
    counts = np.bincount(nearest, minlength=len(goals))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.empty(len(positions), dtype=np.intp)
    rank[order] = np.arange(len(positions)) - starts[nearest[order]]
    return nearest, rank, counts[nearest]


def ring_slots_multigoal(positions: FloatArray, goals: FloatArray, radius: float) -> FloatArray:
    """MultiGoal ring slots ``(N, 2)``: ``g + radius·(cos 2πr/n_g, sin 2πr/n_g)``.

    Args:
        positions: ``(N, 2)`` agent positions.
        goals: ``(M, 2)`` shared goals or ``(N, M, 2)`` per-agent estimates (nearest
            goal and rank from their consensus, the centre from each agent's own estimate).
        radius: Ring radius (the paper's 6.5); 0 sends every agent onto its goal.

    Returns:
        slots: ``(N, 2)``.
    """
    x, g = _check_inputs(positions, goals, "goals")
    if not math.isfinite(radius) or radius < 0:
        raise ValueError(f"radius={radius!r} is invalid: expected a finite number >= 0")
    own = g if g.ndim == 3 else np.broadcast_to(g, (len(x), *g.shape))
    return _ring_slots(np.ascontiguousarray(x), np.ascontiguousarray(consensus(g)), own, float(radius))


@numba.njit(cache=True, nogil=True)
def _ring_slots(x: FloatArray, centres: FloatArray, own: FloatArray, radius: float) -> FloatArray:  # pragma: no cover
    """:func:`nearest_goal_ranks` and the slots in one pass over the agents (compiled: at
    N = 10 the array form's dozen calls cost more than the work).

    Args:
        x: ``(N, 2)`` positions.
        centres: ``(M, 2)`` consensus goals: nearest (ties to the lower index) and ranks.
        own: ``(N, M, 2)`` each agent's estimate of every goal: its slot's centre.
        radius: Ring radius.
    """
    n, m = len(x), len(centres)
    nearest = np.empty(n, dtype=np.intp)
    rank = np.empty(n, dtype=np.intp)
    count = np.zeros(m, dtype=np.intp)
    for i in range(n):
        best, best_d2 = 0, np.inf
        for g in range(m):
            dx, dy = x[i, 0] - centres[g, 0], x[i, 1] - centres[g, 1]
            d2 = dx * dx + dy * dy
            if d2 < best_d2:
                best, best_d2 = g, d2
        nearest[i] = best
        rank[i] = count[best]  # agents of one goal are ranked in index order
        count[best] += 1
    out = np.empty((n, 2))
    for i in range(n):
        g = nearest[i]
        angle = 2.0 * np.pi * rank[i] / count[g]
        out[i, 0] = own[i, g, 0] + radius * math.cos(angle)
        out[i, 1] = own[i, g, 1] + radius * math.sin(angle)
    return out


def tracking_ring(target: FloatArray, n: int, radius: float) -> FloatArray:
    """Tracking ring slots ``(n, 2)``: ``target + radius·(cos 2πi/n, sin 2πi/n)``.

    Args:
        target: ``(2,)`` shared target or ``(n, 2)`` per-agent estimates.
        n: Number of agents ``N``.
        radius: Ring radius (SPIN's 9; APF's 0 puts every agent on the target).

    Returns:
        slots: ``(n, 2)``; slot ``i`` belongs to agent ``i``.
    """
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n={n!r} is invalid: expected an integer >= 1")
    if not math.isfinite(radius) or radius < 0:
        raise ValueError(f"radius={radius!r} is invalid: expected a finite number >= 0")
    t = np.asarray(target, dtype=np.float64)
    if t.shape not in ((2,), (n, 2)):
        raise ValueError(f"target has shape {t.shape}: expected (2,) or ({n}, 2)")
    return t + radius * _unit_ring(int(n))


@lru_cache(maxsize=32)
def _unit_ring(n: int) -> FloatArray:
    """``(n, 2)`` read-only ``(cos 2πi/n, sin 2πi/n)``: the same every step, so computed once."""
    angle = 2.0 * np.pi * np.arange(n) / n
    ring = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    ring.setflags(write=False)
    return ring


def ring_offsets(count: int, radius: float) -> FloatArray:
    """``count`` points ``radius·(cos 2πj/count, sin 2πj/count)`` ``(count, 2)``."""
    angle = 2.0 * np.pi * np.arange(count) / count
    return radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)


def assign_goals(target_kind: str, positions: FloatArray, points: FloatArray, radius: float) -> FloatArray:
    """One goal per agent ``(N, 2)`` by the rule for the scenario's kind of target points.

    * ``"target"`` / ``"goal"``: ring slots of ``radius`` around the nearest point,
      :func:`ring_slots_multigoal`; with one point every agent has it nearest, so this is
      :func:`tracking_ring` around it, taken directly (the same numbers, less work).
    * ``"anchor"``: :func:`ranked_anchor_goals` (``radius`` unused).

    Args:
        target_kind: ``Scenario.target_kind``.
        positions: ``(N, 2)`` agent positions.
        points: ``(N, G, 2)`` per-agent estimates (or ``(G, 2)`` shared) of the goal points.
        radius: Ring radius.

    Raises:
        ValueError: for another ``target_kind``.
    """
    if target_kind == "anchor":
        return ranked_anchor_goals(positions, points)
    if target_kind not in ("target", "goal"):
        raise ValueError(f"target_kind={target_kind!r} is invalid: expected 'target', 'goal' or 'anchor'")
    if points.shape[-2] == 1:
        return tracking_ring(points[..., 0, :], len(positions), radius)
    return ring_slots_multigoal(positions, points, radius)
