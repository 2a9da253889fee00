"""Compiled kernels of the sparse auctions (:mod:`spin_policies.auction`).

- the paper's auction: :func:`auction_rounds` plays the proposal rounds on per-agent
  candidate lists (nearest slots first) and stops when one runs short;
- the local CBAA: each agent's winning-bid and winner lists are sparse rows of
  ``(slot, winning bid, winner)``, sorted by slot (compressed sparse rows ``indptr``,
  ``slot``, ``bid``, ``winner``); :func:`pick_winnable`, :func:`put_bids` and
  :func:`merge_heard` are its auction and consensus steps.

Distances are ``sqrt(dx·dx + dy·dy)`` in IEEE double without ``fastmath``: the same bits as
``np.sqrt(np.einsum("nsk,nsk->ns", d, d))``, so that every decision is the dense version's.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)


# ------------------------------------------------------------------ local CBAA: sparse lists
@_jit
def rows_holding(indptr, winner):  # pragma: no cover - compiled
    """Whether agent ``i`` is the winner of some slot in its own list: ``(N,)`` bool."""
    n = indptr.shape[0] - 1
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            if winner[k] == i:
                out[i] = True
                break
    return out


@_jit
def _find(indptr, slot, i, s):  # pragma: no cover - compiled
    """Position of slot ``s`` in row ``i`` (rows sorted by slot), or ``-1``."""
    lo, hi = indptr[i], indptr[i + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        if slot[mid] < s:
            lo = mid + 1
        else:
            hi = mid
    return lo if lo < indptr[i + 1] and slot[lo] == s else -1


@_jit
def pick_winnable(agents, cand, kd_dist, full, x, slots, indptr, slot, bid, winner):  # pragma: no cover - compiled
    """Among KD-tree candidates, each bidder's best slot that it can win in its own list.

    Agent ``i`` can win slot ``s`` unless its list holds ``s`` with a winning bid above
    ``b_is = −‖x_i − s‖``, or equal to it from a lower-index winner. The best is the nearest
    such slot (ties to the lower slot index). It is certain only if every slot outside the
    candidates is farther (its KD distance, at least ``kd_dist[:, -1]``, clears it).

    Args:
        agents: ``(P,)`` bidders.
        cand: ``(P, k)`` candidate slots, nearest first.
        kd_dist: ``(P, k)`` their KD-tree distances.
        full: Whether the candidates are every slot.

    Returns:
        best: ``(P,)`` slot, ``-1`` if none.
        status: ``(P,)`` 0 certain, 1 the candidates do not settle it (ask for more).
    """
    p, k = cand.shape
    s_count = slots.shape[0]
    best = np.full(p, -1, dtype=np.int64)
    status = np.zeros(p, dtype=np.int64)
    for q in range(p):
        i = agents[q]
        top, who = np.inf, s_count
        for c in range(k):
            s = cand[q, c]
            dx = x[i, 0] - slots[s, 0]
            dy = x[i, 1] - slots[s, 1]
            dist = math.sqrt(dx * dx + dy * dy)
            at = _find(indptr, slot, i, s)
            if at >= 0 and not (-dist > bid[at] or (-dist == bid[at] and i < winner[at])):
                continue
            if dist < top or (dist == top and s < who):
                top, who = dist, s
        if who < s_count:
            best[q] = who
        if not full and not kd_dist[q, k - 1] * (1.0 - 1e-12) > top:
            status[q] = 1
    return best, status


@_jit
def put_bids(indptr, slot, bid, winner, agents, chosen, x, slots):  # pragma: no cover - compiled
    """Rows with agent ``agents[q]``'s own bid on ``chosen[q]`` written in (replacing that slot's entry)."""
    n = indptr.shape[0] - 1
    add = np.zeros(n, dtype=np.int64)
    mine = np.full(n, -1, dtype=np.int64)
    for q in range(agents.shape[0]):
        mine[agents[q]] = chosen[q]
        if _find(indptr, slot, agents[q], chosen[q]) < 0:
            add[agents[q]] = 1
    out_ptr = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        out_ptr[i + 1] = out_ptr[i] + indptr[i + 1] - indptr[i] + add[i]
    e = out_ptr[n]
    o_slot = np.empty(e, dtype=np.int64)
    o_bid = np.empty(e)
    o_win = np.empty(e, dtype=np.int64)
    for i in range(n):
        w = out_ptr[i]
        s_new = mine[i]
        placed = s_new < 0
        b_new = 0.0
        if not placed:
            dx = x[i, 0] - slots[s_new, 0]
            dy = x[i, 1] - slots[s_new, 1]
            b_new = -math.sqrt(dx * dx + dy * dy)
        for k in range(indptr[i], indptr[i + 1]):
            if not placed and slot[k] >= s_new:
                o_slot[w], o_bid[w], o_win[w] = s_new, b_new, i
                w += 1
                placed = True
                if slot[k] == s_new:
                    continue
            o_slot[w], o_bid[w], o_win[w] = slot[k], bid[k], winner[k]
            w += 1
        if not placed:
            o_slot[w], o_bid[w], o_win[w] = s_new, b_new, i
    return out_ptr, o_slot, o_bid, o_win


@_jit
def merge_heard(indptr, slot, bid, winner, nbr, nbr_mask):  # pragma: no cover - compiled
    """One consensus round: each row becomes, per slot, the best entry over itself and the rows it hears.

    The best is the highest bid, ties to the lower winner index (a total order, so the
    order in which rows are heard does not matter).

    Args:
        nbr: ``(N, k)`` the agents each agent hears.
        nbr_mask: ``(N, k)`` which of them are real.
    """
    n, kk = nbr.shape
    out_ptr = np.zeros(n + 1, dtype=np.int64)
    size = 0
    for i in range(n):  # an upper bound on each merged row
        size += indptr[i + 1] - indptr[i]
        for c in range(kk):
            if nbr_mask[i, c]:
                size += indptr[nbr[i, c] + 1] - indptr[nbr[i, c]]
    o_slot = np.empty(size, dtype=np.int64)
    o_bid = np.empty(size)
    o_win = np.empty(size, dtype=np.int64)
    rows = np.empty(kk + 1, dtype=np.int64)
    pos = np.empty(kk + 1, dtype=np.int64)
    w = 0
    for i in range(n):
        r = 0
        rows[r] = i
        r += 1
        for c in range(kk):
            if nbr_mask[i, c]:
                rows[r] = nbr[i, c]
                r += 1
        for t in range(r):
            pos[t] = indptr[rows[t]]
        while True:  # k-way merge by slot
            s_min = -1
            for t in range(r):
                if pos[t] < indptr[rows[t] + 1] and (s_min < 0 or slot[pos[t]] < s_min):
                    s_min = slot[pos[t]]
            if s_min < 0:
                break
            b_best, w_best = -np.inf, n
            for t in range(r):
                if pos[t] < indptr[rows[t] + 1] and slot[pos[t]] == s_min:
                    b, who = bid[pos[t]], winner[pos[t]]
                    if b > b_best or (b == b_best and who < w_best):
                        b_best, w_best = b, who
                    pos[t] += 1
            o_slot[w], o_bid[w], o_win[w] = s_min, b_best, w_best
            w += 1
        out_ptr[i + 1] = w
    return out_ptr, o_slot[:w].copy(), o_bid[:w].copy(), o_win[:w].copy()


@_jit
def first_own_slot(indptr, slot, winner):  # pragma: no cover - compiled
    """The lowest slot that agent ``i``'s own list says it wins, else ``-1``: ``(N,)``."""
    n = indptr.shape[0] - 1
    out = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            if winner[k] == i:
                out[i] = slot[k]
                break
    return out


# ------------------------------------------------------------------ the paper's auction: rounds
@_jit
def sort_candidates(cand, dist):  # pragma: no cover - compiled
    """Sort each row of ``(P, k)`` candidates by (distance, slot index), in place (rows arrive nearly sorted)."""
    p, k = cand.shape
    for q in range(p):
        for a in range(1, k):
            c, d = cand[q, a], dist[q, a]
            b = a - 1
            while b >= 0 and (dist[q, b] > d or (dist[q, b] == d and cand[q, b] > c)):
                cand[q, b + 1], dist[q, b + 1] = cand[q, b], dist[q, b]
                b -= 1
            cand[q, b + 1], dist[q, b + 1] = c, d


@_jit
def auction_rounds(open_agents, first, last, cand, cand_dist, bound, free, slot_of):  # pragma: no cover - compiled
    """Rounds of the paper's auction until every agent holds a slot, no slot is free, or a list runs short.

    Each round every open agent proposes to the first free slot of its candidate list
    (``cand[first[a]:last[a]]``, sorted by distance then slot index; ``first`` advances past
    taken slots), which is its nearest free slot when nearer than ``bound[a]``; each slot
    proposed to goes to its nearest proposer, ties to the lower agent index. A round in which
    some list does not settle its agent's proposal is not played.

    Returns:
        open_agents: The agents still without a slot (increasing).
        unsettled: Those of them whose lists must be extended before the next round.
    """
    s = free.shape[0]
    best_dist = np.full(s, np.inf)
    best_agent = np.full(s, -1, dtype=np.int64)
    choice = np.empty(open_agents.shape[0], dtype=np.int64)
    dist = np.empty(open_agents.shape[0])
    n_free = 0
    for j in range(s):
        n_free += free[j]
    p = open_agents.shape[0]
    while p > 0 and n_free > 0:
        short = 0
        for q in range(p):
            a = open_agents[q]
            k = first[a]
            while k < last[a] and not free[cand[k]]:
                k += 1
            first[a] = k
            if k < last[a] and cand_dist[k] < bound[a]:
                choice[q], dist[q] = cand[k], cand_dist[k]
            else:
                choice[q] = -1
                short += 1
        if short:
            unsettled = np.empty(short, dtype=np.int64)
            m = 0
            for q in range(p):
                if choice[q] < 0:
                    unsettled[m] = open_agents[q]
                    m += 1
            return open_agents[:p].copy(), unsettled
        for q in range(p):
            c, a = choice[q], open_agents[q]
            if dist[q] < best_dist[c] or (dist[q] == best_dist[c] and a < best_agent[c]):
                best_dist[c], best_agent[c] = dist[q], a
        for q in range(p):
            c, a = choice[q], open_agents[q]
            if best_agent[c] == a:
                slot_of[a] = c
                free[c] = False
                n_free -= 1
        for q in range(p):  # the scratch arrays back to empty
            best_dist[choice[q]] = np.inf
            best_agent[choice[q]] = -1
        m = 0
        for q in range(p):
            if slot_of[open_agents[q]] < 0:
                open_agents[m] = open_agents[q]
                m += 1
        p = m
    return open_agents[:p].copy(), np.empty(0, dtype=np.int64)
