"""Auction baselines: the paper's Distributed Auction-CBBA and a sensing-local CBAA (docs/baselines.md).

**Slots.** Every goal point of the scenario (``Scenario.goal_points``: its targets, for the
built-in scenarios) carries a ring of ``⌈N/M⌉`` slots at angles ``2πj/count`` (so ``N``
slots at radius 9 around the Tracking target, ``⌈N/3⌉`` per goal at 6.5 in MultiGoal,
``⌈N/9⌉`` per anchor at 2.5 in Coverage), in target order; slot ``j`` of target ``m`` has
index ``m·count + j``. The ring radius and pin are per scenario; a scenario the paper did
not run takes those of the built-in scenario with the same target kind
(:func:`~spin_policies.base.per_scenario`).

**Auction** (:func:`auction_assign`, :class:`CbbaPolicy`, as the paper ran it). Benefit
``b_ij = −‖x_i − s_j‖``; each step, from scratch: every unassigned agent proposes to its
best free slot, each slot keeps its best proposer (ties to the lower agent index), until
every agent or every slot is assigned; an agent left over takes its best slot.

**Local CBAA** (:class:`LocalCbbaPolicy`, beyond the paper; Choi, Brunet & How 2009):
each agent keeps its own winning-bid list and winners list over the slots and
exchanges them only with the peers it senses (the peer slots of its observation).
Per step, ``consensus_rounds`` rounds of (auction: an agent that holds no slot bids on
its best slot that it can win in its own lists; consensus: per slot, the highest bid
over the agent and its neighbours, ties to the lower agent index). Lists are rebuilt
each step from the slots held at the previous step (each holder re-bids with its
current benefit), so no stale bid outlives its bidder, and conflicts between agents
that cannot sense each other resolve over steps, as they approach.

**Control**, both: ``u = 0.92(s − x) + 9.5 Σ_{all j} (x − x_j)/max(d, 1)² + 0.5·B``
(wall margin 18), ``P = [(1 − pin)·dir(u), pin]`` with pin 0.04 (0.06 Coverage) and the
action ``[P_pin, P_W, P_E, P_S, P_N]``. The policy-entropy metric of these policies is
taken from the *bid distribution* ``[0.96·softmax(−‖x − s_j‖) over slots, 0.04]``,
which has ``n_slots + 1`` entries: :meth:`CbbaPolicy.behaviour_distribution` returns
that ``(N, n_slots + 1)`` array; the 5-way ``P`` is :meth:`CbbaPolicy.control_distribution`.

Target estimates: the auction runs on the consensus targets (all agents must agree on
the slot set to auction it); each agent then steers to its slot placed on its own
estimate of the slot's target (see :mod:`spin_policies.targets`).

**Swarm scale.** Up to ``dense_max`` agents (256) both auctions run on the dense ``(N, S)``
distance matrix as above. Beyond, they run on a KD-tree over the slots and sparse lists
(:mod:`spin_policies.auction`), which give the same assignments in ``O(N + S)`` memory; the
repulsion over every peer stays global, as the paper defines it (``O(N²)`` work, compiled,
:func:`~spin_policies.swarm_kernels.inverse_square_sum`); the bid distribution is only built
when asked for, and the policy-entropy metric reads :meth:`CbbaPolicy.behaviour_entropy`
instead, computed without the ``(N, S)`` matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.special import softmax

from spin_envs.config import is_number, require
from spin_policies import swarm_kernels
from spin_policies.apf import radial_pair_sum
from spin_policies.auction import local_cbaa_assign, sparse_auction_assign
from spin_policies.base import (
    BasePolicy,
    FloatArray,
    JointView,
    PolicyContext,
    boundary_field,
    control_to_distribution,
    distribution_to_action,
    per_scenario,
)
from spin_policies.targets import consensus, ring_offsets

IntArray = NDArray[np.intp]


def _check(
    owner: str, name: str, value: float, low: float = 0.0, high: float = math.inf, open_high: bool = False
) -> None:
    ok = is_number(value) and low <= value and (value < high if open_high else value <= high)
    require(ok, f"{owner}.{name}", value, f"a finite number in [{low}, {high}{')' if open_high else ']'}")


@dataclass(frozen=True)
class CbbaSlots:
    """Slot ring and pin of one scenario.

    Attributes:
        radius: Radius of each target's ring of ``⌈N/M⌉`` slots.
        pin: Probability of the ``pin`` behaviour in the control distribution.
    """

    radius: float
    pin: float

    def __post_init__(self) -> None:
        _check("CbbaSlots", "radius", self.radius)
        _check("CbbaSlots", "pin", self.pin, 0.0, 1.0, open_high=True)


@dataclass(frozen=True)
class CbbaConfig:
    """Auction-CBBA configuration; defaults are the paper's.

    Attributes:
        tracking: Tracking slots: ``N`` at radius 9, pin 0.04.
        multi_goal: MultiGoal slots: ``⌈N/3⌉`` per goal at radius 6.5, pin 0.04.
        coverage: Coverage slots: ``⌈N/9⌉`` per anchor at radius 2.5, pin 0.06.
        attraction: Gain on ``s − x``.
        repulsion: Gain on ``Σ_j (x − x_j)/max(d, 1)²`` over every peer.
        boundary: Gain on the wall field ``B``.
        boundary_margin: Width of the wall field.
        bid_pin: Pin mass of the bid distribution used for the policy-entropy metric.
        consensus_rounds: :class:`LocalCbbaPolicy` only: auction/consensus rounds per step.
        dense_max: Up to this many agents the auctions use the dense ``(N, S)`` distance
            matrix; above it a KD-tree and sparse lists (the same assignments, less memory).
    """

    tracking: CbbaSlots = CbbaSlots(9.0, 0.04)
    multi_goal: CbbaSlots = CbbaSlots(6.5, 0.04)
    coverage: CbbaSlots = CbbaSlots(2.5, 0.06)
    attraction: float = 0.92
    repulsion: float = 9.5
    boundary: float = 0.5
    boundary_margin: float = 18.0
    bid_pin: float = 0.04
    consensus_rounds: int = 3
    dense_max: int = 256

    def __post_init__(self) -> None:
        for f in fields(self):
            if isinstance(f.default, CbbaSlots) and not isinstance(getattr(self, f.name), CbbaSlots):
                raise TypeError(f"CbbaConfig.{f.name} must be a CbbaSlots, got {type(getattr(self, f.name)).__name__}")
        for name in ("attraction", "repulsion", "boundary"):
            _check("CbbaConfig", name, getattr(self, name))
        _check("CbbaConfig", "boundary_margin", self.boundary_margin, 1e-9)
        _check("CbbaConfig", "bid_pin", self.bid_pin, 0.0, 1.0, open_high=True)
        rounds = self.consensus_rounds
        ok = isinstance(rounds, int) and not isinstance(rounds, bool) and rounds >= 1
        require(ok, "CbbaConfig.consensus_rounds", rounds, "an integer >= 1")
        ok = isinstance(self.dense_max, int) and not isinstance(self.dense_max, bool) and self.dense_max >= 0
        require(ok, "CbbaConfig.dense_max", self.dense_max, "an integer >= 0")

    def by_scenario(self) -> dict[str, CbbaSlots]:
        """The slot rings per built-in scenario (:func:`~spin_policies.base.per_scenario`)."""
        return {"tracking": self.tracking, "multi_goal": self.multi_goal, "coverage": self.coverage}


def slot_layout(targets: FloatArray, n_agents: int, radius: float) -> tuple[FloatArray, IntArray, FloatArray]:
    """Slots on rings around the targets, in target order.

    Args:
        targets: ``(M, 2)`` shared targets.
        n_agents: ``N``; each target gets ``⌈N/M⌉`` slots.
        radius: Ring radius.

    Returns:
        slots: ``(S, 2)`` slot positions, ``S = M·⌈N/M⌉``.
        owner: ``(S,)`` target index of each slot.
        offsets: ``(S, 2)`` slot minus its target.
    """
    count = -(-n_agents // len(targets))
    offsets = np.tile(ring_offsets(count, radius), (len(targets), 1))
    owner = np.repeat(np.arange(len(targets)), count)
    return targets[owner] + offsets, owner, offsets


def slot_distances(positions: FloatArray, slots: FloatArray) -> FloatArray:
    """``‖x_i − s_j‖`` ``(N, S)``."""
    diff = positions[:, None, :] - slots[None, :, :]
    return np.sqrt(np.einsum("nsk,nsk->ns", diff, diff))


def auction_assign(benefit: FloatArray) -> IntArray:
    """The paper's iterative auction: slot index ``(N,)`` for every agent.

    Rounds (never a loop over agents): every unassigned agent proposes to its best
    free slot (ties to the lower slot index); each slot proposed to keeps its best
    proposer (ties to the lower agent index); repeat until every agent or every slot
    is assigned. An agent left over takes its best slot, shared with its winner.

    Args:
        benefit: ``(N, S)`` benefit of slot ``j`` to agent ``i`` (higher is better).
    """
    n, s = benefit.shape
    slot_of = np.full(n, -1, dtype=np.intp)
    free = np.ones(s, dtype=bool)
    while True:
        open_agents = np.nonzero(slot_of < 0)[0]
        free_slots = np.nonzero(free)[0]
        if len(open_agents) == 0 or len(free_slots) == 0:
            break
        # Best free slot of every open agent (argmax: ties to the lower slot index).
        choice = free_slots[np.argmax(benefit[np.ix_(open_agents, free_slots)], axis=1)]
        offer = benefit[open_agents, choice]
        # Per slot, the best offer; ties to the lower agent index.
        order = np.lexsort((open_agents, -offer, choice))
        first = np.ones(len(order), dtype=bool)
        first[1:] = choice[order][1:] != choice[order][:-1]
        winners = order[first]
        slot_of[open_agents[winners]] = choice[winners]
        free[choice[winners]] = False
    left = slot_of < 0
    slot_of[left] = np.argmax(benefit[left], axis=1)
    return slot_of


#: Above this many agents the all-pairs repulsion runs compiled instead of in NumPy blocks.
REPULSION_DENSE_MAX = 128


def cbba_repulsion(positions: FloatArray) -> FloatArray:
    """``Σ_{j ≠ i} (x_i − x_j)/max(d_ij, 1)²`` over every peer ``(N, 2)``.

    Dense NumPy up to :data:`REPULSION_DENSE_MAX` agents; above, the compiled all-pairs sum
    (the same terms, ``max(d², 1)`` for ``max(d, 1)²``; equal to rounding).
    """
    x = np.asarray(positions, dtype=np.float64)
    if len(x) <= REPULSION_DENSE_MAX:
        return radial_pair_sum(x, lambda d: np.maximum(d, 1.0) ** -2)
    return swarm_kernels.inverse_square_sum(np.ascontiguousarray(x[:, 0]), np.ascontiguousarray(x[:, 1]))


class CbbaPolicy(BasePolicy):
    """Distributed Auction-CBBA as the paper ran it (see the module docstring).

    Args:
        context: What the policy knows of the env.
        config: A :class:`CbbaConfig`; ``None`` takes the paper's defaults.
    """

    config_cls = CbbaConfig

    def __init__(self, context: PolicyContext, config: CbbaConfig | None = None) -> None:
        super().__init__(context, config)
        # The last step's positions, slot targets, slots and distances (None above dense_max):
        # the bid distribution and its entropy are built from them only when asked for.
        self._last: tuple[FloatArray, FloatArray, FloatArray, FloatArray | None] | None = None
        self._bids: FloatArray | None = None
        self.assignment: IntArray | None = None
        #: The scenario's slot settings.
        self.slots: CbbaSlots = per_scenario(self.config.by_scenario(), self.task, "CbbaConfig")

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._last = self._bids = None
        self.assignment = None

    def behaviour_distribution(self) -> FloatArray | None:
        """``(N, n_slots + 1)`` bid distribution ``[(1 − bid_pin)·softmax(−‖x − s_j‖), bid_pin]``.

        Built on the first call after a step: ``O(N · S)`` memory (0.8 GB at N = 10,000).
        """
        if self._bids is None and self._last is not None:
            x, _, slots, dist = self._last
            dist = slot_distances(x, slots) if dist is None else dist
            pin = self.config.bid_pin
            self._bids = np.concatenate([(1.0 - pin) * softmax(-dist, axis=1), np.full((len(x), 1), pin)], axis=1)
        return self._bids

    def behaviour_entropy(self) -> FloatArray | None:
        """``(N,)`` entropy (nats) of each agent's bid distribution, without building it (the metric's input)."""
        if self._last is None:
            return None
        x, targets, slots, _ = self._last
        count = len(slots) // len(targets)
        return swarm_kernels.bid_entropy(x, slots, targets, count, float(self.slots.radius), float(self.config.bid_pin))

    def control_distribution(self) -> FloatArray | None:
        """``(N, 5)`` control distribution ``P`` over ``[N, S, E, W, pin]`` behind the last action."""
        return self._distribution

    def _assign(self, view: JointView, slots: FloatArray, dist: FloatArray | None) -> IntArray:
        """Slot per agent: the auction on ``dist`` ``(N, S)``, or without it (``None``) at swarm scale."""
        return sparse_auction_assign(view.positions, slots) if dist is None else auction_assign(-dist)

    def _act(self, view: JointView) -> tuple[FloatArray, FloatArray]:
        cfg, ctx, x = self.config, self.context, np.ascontiguousarray(view.positions)
        points = self.goal_points(view)
        targets = consensus(points)
        slots, owner, offsets = slot_layout(targets, ctx.n_agents, self.slots.radius)
        dist = slot_distances(x, slots) if len(x) <= cfg.dense_max else None
        self.assignment = self._assign(view, slots, dist)
        goal = points[np.arange(len(x)), owner[self.assignment]] + offsets[self.assignment]
        u = (
            cfg.attraction * (goal - x)
            + cfg.repulsion * cbba_repulsion(x)
            + cfg.boundary * boundary_field(x, ctx.arena_size, cfg.boundary_margin)
        )
        self._last, self._bids = (x, np.ascontiguousarray(targets), slots, dist), None
        p = control_to_distribution(u, self.slots.pin)
        return distribution_to_action(p), p


def sensed_neighbours(view: JointView) -> tuple[IntArray, NDArray[np.bool_]]:
    """Indices ``(N, k)`` and mask ``(N, k)`` of the peers each agent senses.

    A peer slot holds a relative position only; it is identified with the agent whose
    broadcast position is nearest to ``own position + relative position`` (exact with
    clean observations, the most plausible peer under noise). An agent never counts
    as its own neighbour.
    """
    n, k = view.peer_mask.shape
    if n < 2 or k == 0:
        return np.zeros((n, k), dtype=np.intp), np.zeros((n, k), dtype=bool)
    guess = view.positions[:, None, :] + view.peers
    _, idx = cKDTree(view.positions).query(guess.reshape(-1, 2), k=1)
    idx = idx.reshape(n, k).astype(np.intp)
    mask = view.peer_mask & (idx != np.arange(n)[:, None])
    return np.where(mask, idx, 0), mask


class LocalCbbaPolicy(CbbaPolicy):
    """Decentralised CBAA over sensing links (Choi, Brunet & How 2009); see the module docstring.

    State: the slot each agent held at the previous step, reset by :meth:`reset`.
    Same control law, slots and bid distribution as :class:`CbbaPolicy`.
    """

    def __init__(self, context: PolicyContext, config: CbbaConfig | None = None) -> None:
        super().__init__(context, config)
        self._held: IntArray | None = None

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._held = None

    def _assign(self, view: JointView, slots: FloatArray, dist: FloatArray | None) -> IntArray:
        nbr, nbr_mask = sensed_neighbours(view)
        if dist is None:  # swarm scale: the same auction on sparse lists
            assignment, self._held = local_cbaa_assign(
                view.positions, slots, self._held, nbr, nbr_mask, self.config.consensus_rounds
            )
            return assignment
        n, s = dist.shape
        agents = np.arange(n)
        bid = -dist  # benefit, higher is better
        win_bid = np.full((n, s), -np.inf)  # agent i's belief of each slot's winning bid
        winner = np.full((n, s), n, dtype=np.intp)  # ... and of its winner (n: nobody)
        if self._held is not None and len(self._held) == n:
            holding = self._held >= 0
            win_bid[agents[holding], self._held[holding]] = bid[agents[holding], self._held[holding]]
            winner[agents[holding], self._held[holding]] = agents[holding]
        for _ in range(self.config.consensus_rounds):
            # Auction: an agent holding nothing bids on the best slot it can win.
            holds = (winner == agents[:, None]).any(axis=1)
            can_win = (bid > win_bid) | ((bid == win_bid) & (agents[:, None] < winner))
            options = np.where(can_win, bid, -np.inf)
            best = np.argmax(options, axis=1)
            bidding = ~holds & np.isfinite(options[agents, best])
            win_bid[agents[bidding], best[bidding]] = bid[agents[bidding], best[bidding]]
            winner[agents[bidding], best[bidding]] = agents[bidding]
            # Consensus: per slot, the best (bid, lower index) over self and sensed peers.
            top, best_winner = win_bid.copy(), winner.copy()
            for slot in range(nbr.shape[1]):  # peer slots (k_max), not agents
                heard = nbr_mask[:, slot, None]
                nb_bid = np.where(heard, win_bid[nbr[:, slot]], -np.inf)
                nb_winner = np.where(heard, winner[nbr[:, slot]], n)
                better = (nb_bid > top) | ((nb_bid == top) & (nb_winner < best_winner))
                top = np.where(better, nb_bid, top)
                best_winner = np.where(better, nb_winner, best_winner)
            win_bid, winner = top, best_winner
        mine = winner == agents[:, None]
        held = np.where(mine.any(axis=1), np.argmax(mine, axis=1), -1)
        self._held = held
        # An agent without a slot steers to its best slot, as in the paper's auction.
        return np.where(held >= 0, held, np.argmax(bid, axis=1))
