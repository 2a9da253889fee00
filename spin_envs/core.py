"""The world core: pure functions on stacked arrays (SPEC §2).

Positions and velocities are ``(N, 2)`` float64 arrays, targets ``(M, 2)``. Nothing
here loops over agents in Python; neighbourhoods use a dense ``N×N`` distance matrix
for small ``N`` and :class:`scipy.spatial.cKDTree` above :data:`DENSE_MAX`, and one
query per step (:class:`PairCache`) serves the exclusion sweeps and the observations.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from spin_envs.config import WorldConfig

FloatArray = NDArray[np.float64]

#: Above this many agents neighbourhood queries switch from dense matrices to a KD-tree.
DENSE_MAX = 128

#: Below this many directed peer links, observations sort them in one lexsort.
SMALL_LINKS = 2048

#: Action layout, the MPE continuous order.
ACTION_NAMES = ("hold", "left", "right", "down", "up")


def sample_start(rng: np.random.Generator, cfg: WorldConfig) -> FloatArray:
    """Rejection-sample start positions uniform in ``[m, L − m]²`` with centre gap ≥ 2r.

    Candidates are drawn in vectorised rounds: a candidate is kept when it is far
    enough from every accepted agent and from every lower-indexed candidate of its
    round, so the result depends only on the generator's state.

    Args:
        rng: The env's seeded generator.
        cfg: World configuration.

    Returns:
        positions: ``(N, 2)`` float64.

    Raises:
        RuntimeError: if the arena is too crowded to place every agent.
    """
    n, gap = cfg.n_agents, cfg.min_distance
    low, high = cfg.start_margin, cfg.arena_size - cfg.start_margin
    accepted = np.empty((0, 2))
    for _ in range(1000):
        need = n - len(accepted)
        if need == 0:
            return accepted
        cand = rng.uniform(low, high, size=(need, 2))
        ok = np.ones(need, dtype=bool)
        if len(accepted) and gap > 0:
            dist, _ = cKDTree(accepted).query(cand, k=1)
            ok &= dist >= gap
        if gap > 0 and need > 1:
            pairs = cKDTree(cand).query_pairs(gap, output_type="ndarray")
            # A conflict inside the round drops the higher-indexed candidate.
            if len(pairs):
                ok[pairs.max(axis=1)] = False
        accepted = np.concatenate([accepted, cand[ok]])
    raise RuntimeError(
        f"could not place n_agents={n} at min distance {gap} in arena_size={cfg.arena_size}; "
        "lower n_agents or raise arena_size"
    )


def actions_to_accel(actions: NDArray[np.floating]) -> FloatArray:
    """Map ``(N, 5)`` actions ``[hold, left, right, down, up]`` to accelerations ``(N, 2)``."""
    a = np.asarray(actions, dtype=np.float64)
    return np.stack([a[:, 2] - a[:, 1], a[:, 4] - a[:, 3]], axis=1)


def bounce(positions: FloatArray, velocities: FloatArray, cfg: WorldConfig) -> None:
    """Clamp agents onto the walls and damp-reverse the hitting component, in place."""
    out = (positions < 0.0) | (positions > cfg.arena_size)
    if out.any():
        np.clip(positions, 0.0, cfg.arena_size, out=positions)
        velocities[out] *= cfg.wall_bounce


def _squared_lengths(dx: FloatArray, dy: FloatArray) -> FloatArray:
    # Written out rather than einsum: several times faster on short rows, same bits.
    return dx * dx + dy * dy


class PairCache:
    """Candidate pairs from one neighbourhood query, reused while agents move little.

    One step needs close pairs several times: each exclusion sweep (pairs closer than
    ``2r``) and then the observations (pairs within ``sense_radius``). A single query
    at radius ``radius`` on reference positions ``ref`` gives a superset of every pair
    that is closer than ``radius − δ₁ − δ₂`` at positions where the two largest
    displacements from ``ref`` are ``δ₁, δ₂``; :meth:`within` filters that superset on
    the current positions and re-queries only when the bound no longer holds. The
    filtered pairs are exactly those a fresh query would give, so results never
    depend on the cache.

    Args:
        positions: ``(N, 2)`` reference positions (copied).
        radius: Query radius (inclusive).
    """

    def __init__(self, positions: FloatArray, radius: float) -> None:
        self.ref = np.array(positions, dtype=np.float64)
        self.radius = float(radius)
        self.i, self.j = _pairs_within(self.ref, self.radius)

    def _holds(self, positions: FloatArray, distance: float) -> bool:
        n = len(positions)
        if n < 2:
            return True
        shift2 = _squared_lengths(positions[:, 0] - self.ref[:, 0], positions[:, 1] - self.ref[:, 1])
        # The two largest displacements bound how much any pair distance can have shrunk.
        first = int(shift2.argmax())
        top1 = float(shift2[first])
        shift2[first] = 0.0
        moved = np.sqrt(top1) + np.sqrt(float(shift2.max()))
        # A small relative slack keeps rounding from ever dropping a boundary pair.
        return distance + moved + 1e-9 * (1.0 + self.radius) <= self.radius

    def within(
        self, positions: FloatArray, distance: float, strict: bool
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], FloatArray]:
        """Pairs closer than ``distance`` on ``positions``: ``(i, j, d²)``, each ``(P,)``, ``i < j``, any order.

        Args:
            positions: ``(N, 2)`` current positions.
            distance: Pair distance threshold.
            strict: ``d < distance`` if True, ``d <= distance`` otherwise.
        """
        if not self._holds(positions, distance):
            self.__init__(positions, max(self.radius, distance + 1.0))
        x, y = positions[:, 0], positions[:, 1]
        d2 = _squared_lengths(x.take(self.i) - x.take(self.j), y.take(self.i) - y.take(self.j))
        keep = np.flatnonzero(d2 < distance * distance if strict else d2 <= distance * distance)
        return self.i.take(keep), self.j.take(keep), d2.take(keep)

    def subset(self, radius: float) -> PairCache:
        """A cache of the same reference positions holding only its pairs within ``radius``."""
        if radius >= self.radius:
            return self
        sub = object.__new__(PairCache)
        sub.ref, sub.radius = self.ref, float(radius)
        x, y = self.ref[:, 0], self.ref[:, 1]
        d2 = _squared_lengths(x.take(self.i) - x.take(self.j), y.take(self.i) - y.take(self.j))
        keep = np.flatnonzero(d2 <= sub.radius * sub.radius)
        sub.i, sub.j = self.i.take(keep), self.j.take(keep)
        return sub


def _pairs_within(positions: FloatArray, radius: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """All pairs ``i < j`` with centre distance ``<= radius``, as two ``(P,)`` arrays (order unspecified)."""
    n = len(positions)
    if n < 2 or radius < 0:
        empty = np.empty(0, dtype=np.intp)
        return empty, empty
    if n <= DENSE_MAX:
        d2 = _squared_lengths(
            positions[:, 0, None] - positions[None, :, 0], positions[:, 1, None] - positions[None, :, 1]
        )
        i, j = np.nonzero(np.triu(d2 <= radius * radius, k=1))
        return i.astype(np.intp), j.astype(np.intp)
    # An unbalanced tree builds about twice as fast and queries as fast for these clouds.
    pairs = cKDTree(positions, balanced_tree=False).query_pairs(radius, output_type="ndarray")
    pairs = pairs.astype(np.intp, copy=False)
    return np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])


def _index_order(i: NDArray[np.intp], j: NDArray[np.intp], n: int) -> NDArray[np.intp]:
    """The permutation that sorts unique pairs ``(i, j)`` lexicographically (one integer key)."""
    return np.argsort(i * n + j) if len(i) > 1 else np.zeros(len(i), dtype=np.intp)


def overlapping_pairs(positions: FloatArray, distance: float, cache: PairCache | None = None) -> NDArray[np.intp]:
    """Index pairs ``(P, 2)`` with ``i < j`` whose centres are closer than ``distance``, in index order.

    Args:
        positions: ``(N, 2)``.
        distance: Strict threshold on the centre distance.
        cache: Optional :class:`PairCache` to draw candidates from (same result).
    """
    n = len(positions)
    if n < 2 or distance <= 0:
        return np.empty((0, 2), dtype=np.intp)
    if cache is None:
        cache = PairCache(positions, distance + 1.0)
    i, j, _ = cache.within(positions, distance, strict=True)
    order = _index_order(i, j, n)
    return np.stack([i.take(order), j.take(order)], axis=1)


def resolve_overlaps(
    positions: FloatArray, velocities: FloatArray, cfg: WorldConfig, cache: PairCache | None = None
) -> None:
    """Body exclusion, in place: up to ``cfg.exclusion_sweeps`` vectorised sweeps.

    Each sweep finds every overlapping pair on the current positions and pushes both
    members apart along the pair normal by half the penetration (Jacobi-style: the
    pushes of one sweep are summed, in pair index order), multiplies a member's
    velocity by ``push_velocity_factor`` once per pair it is in, then clamps into the
    arena as the wall bounce does. Coincident centres are separated along +x (lower
    index to the left), so the result is deterministic.

    Args:
        positions: ``(N, 2)``, updated in place.
        velocities: ``(N, 2)``, updated in place.
        cfg: World configuration.
        cache: Optional :class:`PairCache` built near ``positions`` (same result, faster).
    """
    gap = cfg.min_distance
    n = len(positions)
    if n < 2 or gap <= 0 or cfg.exclusion_sweeps == 0:
        return
    # Sweeps only need pairs near contact: a thin candidate list is cheaper to filter.
    cache = PairCache(positions, 2.0 * gap) if cache is None else cache.subset(2.0 * gap)
    x, y = positions[:, 0], positions[:, 1]
    for _ in range(cfg.exclusion_sweeps):
        i, j, d2 = cache.within(positions, gap, strict=True)
        if len(i) == 0:
            return
        # Pair index order fixes the summation order of the pushes, hence the bits.
        order = _index_order(i, j, n)
        i, j, d2 = i.take(order), j.take(order), d2.take(order)
        dx, dy = x.take(i) - x.take(j), y.take(i) - y.take(j)
        dist = np.sqrt(d2)
        apart = dist > 1e-12
        safe = np.maximum(dist, 1e-12)
        half = 0.5 * (gap - dist)
        push_x = np.where(apart, dx / safe, -1.0) * half
        push_y = np.where(apart, dy / safe, 0.0) * half
        # One weighted bincount over [i…, j…] accumulates in the same order as
        # np.add.at(shift, i, push) followed by np.add.at(shift, j, -push).
        members = np.concatenate([i, j])
        x += np.bincount(members, np.concatenate([push_x, -push_x]), minlength=n)
        y += np.bincount(members, np.concatenate([push_y, -push_y]), minlength=n)
        count = np.bincount(members, minlength=n)
        velocities *= (cfg.push_velocity_factor**count)[:, None]
        bounce(positions, velocities, cfg)


def step_dynamics_cached(
    positions: FloatArray, velocities: FloatArray, actions: NDArray[np.floating], cfg: WorldConfig
) -> tuple[FloatArray, FloatArray, PairCache | None]:
    """:func:`step_dynamics`, also returning a :class:`PairCache` for :func:`build_observations`.

    The env's fast path: one neighbourhood query per step instead of one per sweep
    plus one for the observations. The cache is ``None`` for a single agent.
    """
    v = cfg.velocity_retention * velocities + cfg.accel_gain * actions_to_accel(actions)
    speed2 = _squared_lengths(v[:, 0], v[:, 1])
    too_fast = speed2 > cfg.max_speed * cfg.max_speed
    if too_fast.any():
        v[too_fast] *= (cfg.max_speed / np.sqrt(speed2[too_fast]))[:, None]
    x = positions + v
    bounce(x, v, cfg)
    cache = None
    if cfg.exclusion == "sequential":
        from spin_envs.exclusion import resolve_overlaps_sequential  # it builds on this module's pair query

        resolve_overlaps_sequential(x, v, cfg)
    if len(x) >= 2:
        # One neighbourhood query serves the exclusion sweeps and the observations;
        # the margin absorbs the exclusion pushes of a typical step.
        reach = max(cfg.sense_radius if cfg.k_max else 0.0, cfg.min_distance)
        cache = PairCache(x, reach + max(cfg.min_distance, 1.0))
    if cfg.exclusion == "vectorized":
        resolve_overlaps(x, v, cfg, cache)
    return x, v, cache


def step_dynamics(
    positions: FloatArray, velocities: FloatArray, actions: NDArray[np.floating], cfg: WorldConfig
) -> tuple[FloatArray, FloatArray]:
    """One world step for all agents at once (SPEC §2, steps 1–4).

    Args:
        positions: ``(N, 2)`` positions before the step.
        velocities: ``(N, 2)`` velocities before the step.
        actions: ``(N, 5)`` actions in ``[0, 1]``, order ``[hold, left, right, down, up]``.
        cfg: World configuration.

    Returns:
        ``(positions, velocities)`` after the step, new ``(N, 2)`` arrays.
    """
    x, v, _ = step_dynamics_cached(positions, velocities, actions, cfg)
    return x, v


def nearest_peers(
    positions: FloatArray, radius: float, k: int, cache: PairCache | None = None
) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """The ``k`` nearest peers of every agent within ``radius`` (inclusive), nearest first.

    Equidistant peers come in index order, so the result is deterministic.

    Args:
        positions: ``(N, 2)``.
        radius: Sensing radius (inclusive).
        k: Number of peer slots.
        cache: Optional :class:`PairCache` built near ``positions`` (same result, faster).

    Returns:
        index: ``(N, k)`` peer indices (0 where the slot is empty).
        mask: ``(N, k)`` True where the slot holds a peer.
    """
    n = len(positions)
    index = np.zeros((n, k), dtype=np.intp)
    mask = np.zeros((n, k), dtype=bool)
    if n < 2 or k == 0:
        return index, mask
    if cache is None:
        cache = PairCache(positions, radius + 1.0)
    i, j, d2 = cache.within(positions, radius, strict=False)
    if len(i) == 0:
        return index, mask
    links = len(i) * 2
    if links <= SMALL_LINKS:
        # Few links: one lexicographic sort by (agent, d², peer) is cheapest.
        src, dst = np.concatenate([i, j]), np.concatenate([j, i])
        order = np.lexsort((dst, np.concatenate([d2, d2]), src))
        src, dst = src.take(order), dst.take(order)
        counts = np.bincount(src, minlength=n)
        rank = np.arange(links) - (np.cumsum(counts) - counts).take(src)
        keep = np.flatnonzero(rank < k)
        index[src.take(keep), rank.take(keep)] = dst.take(keep)
        mask[src.take(keep), rank.take(keep)] = True
        return index, mask
    # Many links: group them by agent with a CSR conversion (a linear-time bucket
    # sort that leaves each row's peers in index order), then sort each short row.
    rows = csr_matrix((np.arange(1, links + 1), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    if not rows.has_sorted_indices:
        rows.sort_indices()
    counts = np.diff(rows.indptr)
    width = int(counts.max())
    flat = np.arange(links) + np.repeat(np.arange(n) * width - rows.indptr[:-1], counts)
    table = np.full(n * width, np.inf)
    table[flat] = np.concatenate([d2, d2]).take(rows.data - 1)
    peer = np.zeros(n * width, dtype=np.intp)
    peer[flat] = rows.indices
    # A stable sort keeps equidistant peers in index order.
    kk = min(k, width)
    order = np.argsort(table.reshape(n, width), axis=1, kind="stable")[:, :kk]
    pick = (order + (np.arange(n) * width)[:, None]).ravel()
    index[:, :kk] = peer.take(pick).reshape(n, kk)
    mask[:, :kk] = np.isfinite(table.take(pick)).reshape(n, kk)
    index[~mask] = 0
    return index, mask


def obs_dim(n_targets: int, k_max: int) -> int:
    """Observation length ``4 + 2·M + 3·k_max``."""
    return 4 + 2 * n_targets + 3 * k_max


def observation_layout(n_targets: int, k_max: int) -> dict[str, slice]:
    """Named slices of an observation vector (see the README's layout table)."""
    t_end = 4 + 2 * n_targets
    p_end = t_end + 2 * k_max
    return {
        "position": slice(0, 2),
        "velocity": slice(2, 4),
        "targets": slice(4, t_end),
        "peers": slice(t_end, p_end),
        "peer_mask": slice(p_end, p_end + k_max),
    }


def build_observations(
    positions: FloatArray,
    velocities: FloatArray,
    targets: FloatArray,
    cfg: WorldConfig,
    cache: PairCache | None = None,
) -> NDArray[np.float32]:
    """Stacked observations ``(N, 4 + 2M + 3k)`` float32 in raw arena units.

    Layout per agent: own position (2), own velocity (2), targets relative to the
    agent (2·M, target order), the relative positions of up to ``k_max`` nearest
    peers within ``sense_radius`` (2·k_max, nearest first, zero-padded), and the
    peer mask (k_max, 1.0 where the slot holds a peer). ``cache`` is an optional
    :class:`PairCache` built near ``positions`` (same result, faster).
    """
    n, m, k = len(positions), len(targets), cfg.k_max
    obs = np.zeros((n, obs_dim(m, k)), dtype=np.float32)
    obs[:, 0:2] = positions
    obs[:, 2:4] = velocities
    obs[:, 4 : 4 + 2 * m] = (targets[None, :, :] - positions[:, None, :]).reshape(n, 2 * m)
    if k:
        index, mask = nearest_peers(positions, cfg.sense_radius, k, cache)
        flat = index.ravel()
        t_end = 4 + 2 * m
        for axis in (0, 1):
            coord = positions[:, axis]
            obs[:, t_end + axis : t_end + 2 * k : 2] = (coord.take(flat).reshape(n, k) - coord[:, None]) * mask
        obs[:, t_end + 2 * k :] = mask
    return obs
