"""The auctions of :mod:`spin_policies.cbba` without the ``(N, S)`` benefit matrix, for swarms.

Both auctions only ever ask "which slot is nearest to this agent, among the slots it may
take?" (benefit ``−‖x_i − s_j‖``, ties to the lower slot index). A KD-tree over the slots
answers that from a few candidates; each candidate's distance is recomputed with the dense
formula (the same bits), the candidates are ranked by ``(distance, slot index)``, and the
answer is certain once the farthest candidate's tree distance clears the best one (else more
candidates are asked for, up to every slot). Each function returns exactly the assignment
of its dense counterpart:

- :func:`sparse_auction_assign` is :func:`~spin_policies.cbba.auction_assign` of
  ``−slot_distances(positions, slots)``: rounds of proposals to the nearest free slot, each
  slot keeping its best proposer (ties to the lower agent index). Memory ``O(N + S)``.
- :func:`local_cbaa_assign` is :class:`~spin_policies.cbba.LocalCbbaPolicy`'s auction: each
  agent's winning-bid and winner lists hold only the slots it has heard of (those of the
  agents within ``consensus_rounds`` links), so they are stored as sparse rows
  (:mod:`spin_policies.auction_kernels`), memory ``O(N · heard)`` instead of ``O(N · S)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from spin_policies import auction_kernels as K

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Candidates asked of the KD-tree first; four times as many for an answer they leave open.
FIRST_CANDIDATES = 8
#: How much longer a candidate list grows each time it runs short.
GROWTH = 8
#: The tree is rebuilt over the free slots once they are fewer than this share of its slots.
REBUILD = 0.9
#: A tree distance must exceed the best exact one by this relative margin to rule a slot out.
_MARGIN = 1e-12


def _distances(points: FloatArray, slots: FloatArray) -> FloatArray:
    """``‖p_i − s_ij‖`` ``(P, k)`` of ``points (P, 2)`` to ``slots (P, k, 2)``, the dense formula's bits."""
    diff = points[:, None, :] - slots
    return np.sqrt(np.einsum("nsk,nsk->ns", diff, diff))


def nearest_slots(
    points: FloatArray, slots: FloatArray, allowed: NDArray[np.bool_] | None = None, tree: Tree | None = None
) -> tuple[IntArray, FloatArray]:
    """Nearest allowed slot of every point, ties to the lower slot index.

    Args:
        points: ``(P, 2)``.
        slots: ``(S, 2)``.
        allowed: ``(S,)`` which slots may be taken (``None``: all); at least one must be.
        tree: A :class:`Tree` over a superset of the allowed slots (default: all of them).

    Returns:
        slot: ``(P,)`` indices into ``slots``.
        distance: ``(P,)`` their distances (the dense formula's bits).
    """
    tree = tree or Tree(slots)
    best = np.full(len(points), -1, dtype=np.intp)
    dist = np.full(len(points), np.inf)
    todo = np.arange(len(points))
    k = min(FIRST_CANDIDATES, tree.size)
    while len(todo):
        kd, idx = tree.query(points[todo], k)
        cand = tree.ids[idx]
        exact = _distances(points[todo], slots[cand])
        if allowed is not None:
            exact = np.where(allowed[cand], exact, np.inf)
        top = exact.min(axis=1)
        who = np.where(exact == top[:, None], cand, len(slots)).min(axis=1)
        certain = np.isfinite(top) & (kd[:, -1] * (1.0 - _MARGIN) > top) if k < tree.size else np.ones(len(todo), bool)
        done = todo[certain]
        best[done], dist[done] = who[certain], top[certain]
        todo = todo[~certain]
        k = min(4 * k, tree.size)
    return best, dist


class Tree:
    """A KD-tree over some of the slots: ``ids`` (their indices) and :meth:`query` as ``(P, k)`` arrays."""

    def __init__(self, slots: FloatArray, ids: IntArray | None = None) -> None:
        self.ids = np.arange(len(slots)) if ids is None else ids
        self.size = len(self.ids)
        self._tree = cKDTree(slots[self.ids])

    def query(self, points: FloatArray, k: int) -> tuple[FloatArray, IntArray]:
        """Tree distances and positions in ``ids`` of the ``k`` nearest (``k <= size``), ``(P, k)`` each."""
        dist, idx = self._tree.query(points, k=k)
        return np.reshape(dist, (len(points), k)), np.reshape(idx, (len(points), k)).astype(np.intp)


class _Candidates:
    """Each agent's nearest slots, sorted by (distance, slot index), in one growing store.

    Agent ``a``'s list is ``slot[first[a]:last[a]]`` (``first`` advances past taken slots);
    every slot outside it is at least ``bound[a]`` away, or taken (``bound[a] = inf``).
    """

    def __init__(self, n: int) -> None:
        self.first, self.last = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        self.bound, self.k = np.zeros(n), np.zeros(n, dtype=np.int64)
        self.slot, self.dist, self.used = np.zeros(16 * n, dtype=np.int64), np.zeros(16 * n), 0

    def fetch(self, agents: IntArray, x: FloatArray, slots: FloatArray, tree: Tree) -> None:
        """Ask ``tree`` (it holds every free slot) for ``GROWTH`` times more candidates for ``agents``."""
        for k in np.unique(self.k[agents]):
            group = agents[self.k[agents] == k]
            k_new = int(min(max(GROWTH * k, FIRST_CANDIDATES), tree.size))
            kd, idx = tree.query(x[group], k_new)
            cand = tree.ids[idx].astype(np.int64)
            exact = _distances(x[group], slots[cand])
            K.sort_candidates(cand, exact)
            bound = kd[:, -1] * (1.0 - _MARGIN) if k_new < tree.size else np.full(len(group), np.inf)
            need = self.used + cand.size
            if need > len(self.slot):
                grow = max(need, 2 * len(self.slot)) - len(self.slot)
                self.slot = np.concatenate([self.slot, np.zeros(grow, dtype=np.int64)])
                self.dist = np.concatenate([self.dist, np.zeros(grow)])
            self.slot[self.used : need], self.dist[self.used : need] = cand.ravel(), exact.ravel()
            self.first[group] = self.used + k_new * np.arange(len(group))
            self.last[group] = self.first[group] + k_new
            self.bound[group], self.k[group] = bound, k_new
            self.used = need


def sparse_auction_assign(positions: FloatArray, slots: FloatArray) -> IntArray:
    """The paper's iterative auction on ``−‖x_i − s_j‖``: slot index ``(N,)`` for every agent.

    The same rounds as :func:`~spin_policies.cbba.auction_assign` (see there), played by
    :func:`~spin_policies.auction_kernels.auction_rounds`: each agent keeps a list of its nearest
    slots from a KD-tree and proposes to the first free one. A list that runs out, or whose
    first free slot might not be the nearest, is extended before the round is played, from a
    tree rebuilt over the free slots once they are fewer than ``REBUILD`` of those it holds.

    Args:
        positions: ``(N, 2)``.
        slots: ``(S, 2)``, ``S >= 1``.
    """
    x = np.ascontiguousarray(positions, dtype=np.float64)
    slots = np.ascontiguousarray(slots, dtype=np.float64)
    n, s = len(x), len(slots)
    slot_of = np.full(n, -1, dtype=np.int64)
    free = np.ones(s, dtype=bool)
    tree, lists = Tree(slots), _Candidates(n)
    open_agents = np.arange(n, dtype=np.int64)
    lists.fetch(open_agents, x, slots, tree)
    while True:
        open_agents, short = K.auction_rounds(
            open_agents, lists.first, lists.last, lists.slot, lists.dist, lists.bound, free, slot_of
        )
        if not len(short):
            break
        n_free = int(free.sum())
        if n_free < REBUILD * tree.size:
            tree = Tree(slots, np.flatnonzero(free))
            lists.k[:] = 0  # a tree of free slots only: short lists suffice again
        lists.fetch(short, x, slots, tree)
    if len(open_agents):  # more agents than slots: the rest share their nearest slot
        slot_of[open_agents] = nearest_slots(x[open_agents], slots)[0]
    return slot_of.astype(np.intp)


def _winnable(
    bidders: IntArray, x: FloatArray, slots: FloatArray, tree: Tree, rows: tuple[NDArray[Any], ...]
) -> IntArray:
    """Each bidder's nearest slot that it can win in its own list (``-1``: none), see ``pick_winnable``."""
    best = np.full(len(bidders), -1, dtype=np.intp)
    todo = np.arange(len(bidders))
    k = min(FIRST_CANDIDATES, tree.size)
    while len(todo):
        kd, idx = tree.query(x[bidders[todo]], k)
        found, status = K.pick_winnable(bidders[todo], tree.ids[idx], kd, k == tree.size, x, slots, *rows)
        settled = status == 0
        best[todo[settled]] = found[settled]
        todo = todo[~settled]
        k = min(4 * k, tree.size)
    return best


def local_cbaa_assign(
    positions: FloatArray,
    slots: FloatArray,
    held: IntArray | None,
    neighbours: IntArray,
    heard: NDArray[np.bool_],
    rounds: int,
) -> tuple[IntArray, IntArray]:
    """One step of the local CBAA (:class:`~spin_policies.cbba.LocalCbbaPolicy`) on sparse lists.

    Args:
        positions: ``(N, 2)`` broadcast positions.
        slots: ``(S, 2)`` the slots of this step.
        held: ``(N,)`` the slot each agent held at the previous step (``-1``: none), or ``None``.
        neighbours: ``(N, k)`` the agents each agent hears (:func:`~spin_policies.cbba.sensed_neighbours`).
        heard: ``(N, k)`` which of them are real.
        rounds: Auction/consensus rounds.

    Returns:
        assignment: ``(N,)`` the slot each agent steers to (its held slot, else its nearest slot).
        held: ``(N,)`` the slot each agent now holds in its own list (``-1``: none).
    """
    x = np.ascontiguousarray(positions, dtype=np.float64)
    slots = np.ascontiguousarray(slots, dtype=np.float64)
    n = len(x)
    tree = Tree(slots)
    counts = np.zeros(n + 1, dtype=np.int64)
    if held is not None and len(held) == n:
        holders = np.flatnonzero(held >= 0)
        counts[holders + 1] = 1
        slot = held[holders].astype(np.int64)
        bid = -_distances(x[holders], slots[slot][:, None, :])[:, 0]
        winner = holders.astype(np.int64)
    else:
        slot, bid, winner = np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64)
    rows = (np.cumsum(counts), slot, bid, winner)
    nbr = np.ascontiguousarray(neighbours, dtype=np.int64)
    mask = np.ascontiguousarray(heard, dtype=np.bool_)
    for _ in range(rounds):
        bidders = np.flatnonzero(~K.rows_holding(rows[0], rows[3]))
        if len(bidders):
            best = _winnable(bidders, x, slots, tree, rows)
            bids = best >= 0
            rows = K.put_bids(*rows, bidders[bids].astype(np.int64), best[bids].astype(np.int64), x, slots)
        rows = K.merge_heard(*rows, nbr, mask)
    now = K.first_own_slot(rows[0], rows[1], rows[3]).astype(np.intp)
    free_agents = np.flatnonzero(now < 0)
    assignment = now.copy()
    if len(free_agents):
        assignment[free_agents] = nearest_slots(x[free_agents], slots, tree=tree)[0]
    return assignment, now
