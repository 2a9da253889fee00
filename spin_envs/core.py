"""The world core: pure functions on stacked arrays (SPEC §2).

Positions and velocities are ``(N, 2)`` float64 arrays, targets ``(M, 2)``. Nothing
here loops over agents in Python; neighbourhoods use a dense ``N×N`` distance matrix
for small ``N`` and :class:`scipy.spatial.cKDTree` above :data:`DENSE_MAX`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from spin_envs.config import WorldConfig

FloatArray = NDArray[np.float64]

#: Above this many agents neighbourhood queries switch from dense matrices to a KD-tree.
DENSE_MAX = 128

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


def overlapping_pairs(positions: FloatArray, distance: float) -> NDArray[np.intp]:
    """Index pairs ``(P, 2)`` with ``i < j`` whose centres are closer than ``distance``."""
    n = len(positions)
    if n < 2 or distance <= 0:
        return np.empty((0, 2), dtype=np.intp)
    if n <= DENSE_MAX:
        diff = positions[:, None, :] - positions[None, :, :]
        d2 = np.einsum("ijk,ijk->ij", diff, diff)
        i, j = np.nonzero(np.triu(d2 < distance * distance, k=1))
        return np.stack([i, j], axis=1)
    pairs = cKDTree(positions).query_pairs(distance, output_type="ndarray")
    if len(pairs):
        # query_pairs uses <=; keep strict overlaps only, in index order for determinism.
        diff = positions[pairs[:, 0]] - positions[pairs[:, 1]]
        pairs = pairs[np.einsum("ij,ij->i", diff, diff) < distance * distance]
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    return pairs.astype(np.intp)


def resolve_overlaps(positions: FloatArray, velocities: FloatArray, cfg: WorldConfig) -> None:
    """Body exclusion, in place: up to ``cfg.exclusion_sweeps`` vectorised sweeps.

    Each sweep finds every overlapping pair on the current positions and pushes both
    members apart along the pair normal by half the penetration (Jacobi-style: the
    pushes of one sweep are summed), multiplies a member's velocity by
    ``push_velocity_factor`` once per pair it is in, then clamps into the arena as
    the wall bounce does. Coincident centres are separated along +x (lower index
    to the left), so the result is deterministic.
    """
    gap = cfg.min_distance
    n = len(positions)
    for _ in range(cfg.exclusion_sweeps):
        pairs = overlapping_pairs(positions, gap)
        if len(pairs) == 0:
            return
        i, j = pairs[:, 0], pairs[:, 1]
        diff = positions[i] - positions[j]
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        normal = np.where(dist[:, None] > 1e-12, diff / np.maximum(dist, 1e-12)[:, None], np.array([-1.0, 0.0]))
        push = normal * (0.5 * (gap - dist))[:, None]
        shift = np.zeros_like(positions)
        np.add.at(shift, i, push)
        np.add.at(shift, j, -push)
        positions += shift
        count = np.bincount(pairs.ravel(), minlength=n)
        velocities *= (cfg.push_velocity_factor ** count)[:, None]
        bounce(positions, velocities, cfg)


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
    v = cfg.velocity_retention * velocities + cfg.accel_gain * actions_to_accel(actions)
    speed = np.sqrt(np.einsum("ij,ij->i", v, v))
    too_fast = speed > cfg.max_speed
    if too_fast.any():
        v[too_fast] *= (cfg.max_speed / speed[too_fast])[:, None]
    x = positions + v
    bounce(x, v, cfg)
    resolve_overlaps(x, v, cfg)
    return x, v


def nearest_peers(positions: FloatArray, radius: float, k: int) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """The ``k`` nearest peers of every agent within ``radius``, nearest first.

    Args:
        positions: ``(N, 2)``.
        radius: Sensing radius (inclusive).
        k: Number of peer slots.

    Returns:
        index: ``(N, k)`` peer indices (0 where the slot is empty).
        mask: ``(N, k)`` True where the slot holds a peer.
    """
    n = len(positions)
    index = np.zeros((n, k), dtype=np.intp)
    mask = np.zeros((n, k), dtype=bool)
    if n < 2 or k == 0:
        return index, mask
    kk = min(k, n - 1)
    if n <= DENSE_MAX:
        diff = positions[None, :, :] - positions[:, None, :]
        d2 = np.einsum("ijk,ijk->ij", diff, diff)
        np.fill_diagonal(d2, np.inf)
        # Stable sort so that equidistant peers come in index order.
        order = np.argsort(d2, axis=1, kind="stable")[:, :kk]
        dsel = np.take_along_axis(d2, order, axis=1)
        index[:, :kk] = order
        mask[:, :kk] = dsel <= radius * radius
    else:
        dist, idx = cKDTree(positions).query(positions, k=kk + 1, distance_upper_bound=radius)
        dist, idx = dist[:, 1:], idx[:, 1:]
        found = np.isfinite(dist)
        index[:, :kk] = np.where(found, idx, 0)
        mask[:, :kk] = found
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
    positions: FloatArray, velocities: FloatArray, targets: FloatArray, cfg: WorldConfig
) -> NDArray[np.float32]:
    """Stacked observations ``(N, 4 + 2M + 3k)`` float32 in raw arena units.

    Layout per agent: own position (2), own velocity (2), targets relative to the
    agent (2·M, target order), the relative positions of up to ``k_max`` nearest
    peers within ``sense_radius`` (2·k_max, nearest first, zero-padded), and the
    peer mask (k_max, 1.0 where the slot holds a peer).
    """
    n, m, k = len(positions), len(targets), cfg.k_max
    obs = np.zeros((n, obs_dim(m, k)), dtype=np.float32)
    obs[:, 0:2] = positions
    obs[:, 2:4] = velocities
    obs[:, 4 : 4 + 2 * m] = (targets[None, :, :] - positions[:, None, :]).reshape(n, 2 * m)
    if k:
        index, mask = nearest_peers(positions, cfg.sense_radius, k)
        rel = (positions[index] - positions[:, None, :]) * mask[:, :, None]
        t_end = 4 + 2 * m
        obs[:, t_end : t_end + 2 * k] = rel.reshape(n, 2 * k)
        obs[:, t_end + 2 * k :] = mask
    return obs
