"""The world core: pure functions on stacked arrays.

State is positions and velocities ``(E, N, 2)`` float64 and targets ``(E, M, 2)`` for ``E``
copies of a world of ``N`` agents (a single env is ``E = 1``). One step is: actions →
velocity update with a speed cap → move → wall bounce → body exclusion → observations. The
arithmetic lives in the compiled kernels of :mod:`spin_envs.kernels`; this module states the
contract, validates nothing (the envs do) and offers ``(N, 2)`` conveniences over the
batched functions for single states.

The dynamics, per agent: ``v ← clip_speed(0.72·v + 1.35·u)`` with ``u = (right − left,
up − down)`` and ``‖v‖ ≤ 2.6``; ``x ← x + v``; an agent outside ``[0, L]`` is clamped onto
the wall and the hitting velocity component is multiplied by −0.35. Body exclusion then
separates overlapping bodies (centre distance below ``2r = 4``), either pair by pair in
index order exactly as the paper's prototype (``exclusion="sequential"``, the default) or
all pairs of a sweep at once (``"vectorized"``); see :mod:`spin_envs.kernels` for both.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from spin_envs import kernels
from spin_envs.config import WorldConfig

FloatArray = NDArray[np.float64]

#: Up to this many agents neighbourhood queries scan every pair; above it, a grid of cells.
DENSE_MAX = kernels.DENSE_MAX

#: The ``shift`` of :func:`observe` when no agent lies about its position.
_NO_SHIFT = np.zeros((0, 0, 2))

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


def step_world(positions: FloatArray, velocities: FloatArray, actions: FloatArray, cfg: WorldConfig) -> None:
    """One world step for every copy and agent at once, in place.

    Args:
        positions: ``(E, N, 2)`` C-contiguous float64, updated in place.
        velocities: ``(E, N, 2)`` C-contiguous float64, updated in place.
        actions: ``(E, N, 5)`` C-contiguous float64 in ``[0, 1]``, order ``[hold, left, right, down, up]``.
        cfg: World configuration.
    """
    kernels.integrate(
        positions, velocities, actions, cfg.velocity_retention, cfg.accel_gain, cfg.max_speed,
        cfg.arena_size, cfg.wall_bounce,
    )  # fmt: skip
    if cfg.exclusion == "sequential":
        kernels.exclusion_sequential(
            positions, velocities, cfg.min_distance, cfg.push_velocity_factor, cfg.arena_size, cfg.exclusion_sweeps,
            kernels.grid_for(positions.shape[1]),
        )  # fmt: skip
    else:
        kernels.exclusion_vectorized(
            positions, velocities, cfg.min_distance, cfg.push_velocity_factor, cfg.arena_size, cfg.wall_bounce,
            cfg.exclusion_sweeps,
        )  # fmt: skip


def peers(
    positions: FloatArray, cfg: WorldConfig, radius: float | None = None, k: int | None = None
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """The nearest peers of every agent of every copy (see :func:`nearest_peers`).

    Args:
        positions: ``(E, N, 2)`` C-contiguous float64.
        cfg: World configuration (its ``sense_radius`` and ``k_max`` unless given).

    Returns:
        ``(index, mask)``, each ``(E, N, k)``.
    """
    radius = cfg.sense_radius if radius is None else float(radius)
    k = cfg.k_max if k is None else int(k)
    e, n = positions.shape[0], positions.shape[1]
    index = np.empty((e, n, k), np.int64)
    mask = np.empty((e, n, k), np.bool_)
    kernels.nearest_peers(positions, radius, k, cfg.arena_size, index, mask, kernels.grid_for(n))
    return index, mask


def observe(
    positions: FloatArray,
    velocities: FloatArray,
    targets: FloatArray,
    cfg: WorldConfig,
    out: NDArray[np.float32] | None = None,
    shift: FloatArray | None = None,
) -> NDArray[np.float32]:
    """Observations ``(E, N, 4 + 2M + 3·k_max)`` float32 of every copy, in raw arena units.

    Layout per agent: own position (2), own velocity (2), targets relative to the agent
    (2·M, target order), the relative positions of up to ``k_max`` nearest peers within
    ``sense_radius`` (inclusive; 2·k_max, nearest first, ties by index, zero-padded), and the
    peer mask (k_max, 1.0 where the slot holds a peer).

    Args:
        positions: ``(E, N, 2)`` C-contiguous float64.
        velocities: ``(E, N, 2)``.
        targets: ``(E, M, 2)``.
        cfg: World configuration.
        out: Optional output array of the right shape.
        shift: Optional ``(E, N, 2)`` displacement each agent adds to the position its
            peers see (byzantine agents); peers are still chosen by true distance.
    """
    e, n, m = positions.shape[0], positions.shape[1], targets.shape[1]
    obs = np.empty((e, n, obs_dim(m, cfg.k_max)), np.float32) if out is None else out
    offsets = _NO_SHIFT if shift is None else np.ascontiguousarray(shift, dtype=np.float64)
    kernels.observe(
        positions, velocities, targets, cfg.sense_radius, cfg.k_max, cfg.arena_size, offsets, obs, kernels.grid_for(n)
    )
    return obs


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


# ------------------------------------------------------- single-state helpers
def _batch(array: NDArray[Any], width: int) -> FloatArray:
    return np.array(array, dtype=np.float64, order="C").reshape(1, -1, width)


def step_dynamics(
    positions: FloatArray, velocities: FloatArray, actions: NDArray[np.floating], cfg: WorldConfig
) -> tuple[FloatArray, FloatArray]:
    """One world step of a single state (:func:`step_world` with ``E = 1``).

    Args:
        positions: ``(N, 2)`` positions before the step.
        velocities: ``(N, 2)`` velocities before the step.
        actions: ``(N, 5)`` actions in ``[0, 1]``, order ``[hold, left, right, down, up]``.
        cfg: World configuration.

    Returns:
        ``(positions, velocities)`` after the step, new ``(N, 2)`` arrays.
    """
    x, v = _batch(positions, 2), _batch(velocities, 2)
    step_world(x, v, _batch(actions, 5), cfg)
    return x[0], v[0]


def nearest_peers(
    positions: FloatArray, radius: float, k: int, arena_size: float | None = None
) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """The ``k`` nearest peers of every agent within ``radius`` (inclusive), nearest first, ties by index.

    Args:
        positions: ``(N, 2)``.
        radius: Sensing radius (inclusive).
        k: Number of peer slots.
        arena_size: Side of the arena holding the points (sizes the cell grid of large
            swarms); ``None`` takes the points' extent.

    Returns:
        index: ``(N, k)`` peer indices (0 where the slot is empty).
        mask: ``(N, k)`` True where the slot holds a peer.
    """
    x = _batch(positions, 2)
    side = float(x.max(initial=0.0)) + 1.0 if arena_size is None else float(arena_size)
    index = np.empty((1, x.shape[1], k), np.int64)
    mask = np.empty((1, x.shape[1], k), np.bool_)
    kernels.nearest_peers(x, float(radius), int(k), side, index, mask, kernels.grid_for(x.shape[1]))
    return index[0].astype(np.intp), mask[0]


def build_observations(
    positions: FloatArray, velocities: FloatArray, targets: FloatArray, cfg: WorldConfig
) -> NDArray[np.float32]:
    """Observations ``(N, obs_dim)`` of a single state (:func:`observe` with ``E = 1``)."""
    result: NDArray[np.float32] = observe(_batch(positions, 2), _batch(velocities, 2), _batch(targets, 2), cfg)[0]
    return result


def overlapping_pairs(positions: FloatArray, distance: float) -> NDArray[np.intp]:
    """Index pairs ``(P, 2)`` with ``i < j`` whose centres are closer than ``distance``, in index order."""
    x = np.asarray(positions, dtype=np.float64)
    if len(x) < 2 or distance <= 0:
        return np.empty((0, 2), dtype=np.intp)
    pairs = cKDTree(x).query_pairs(np.nextafter(distance, 0.0), output_type="ndarray").astype(np.intp)
    d2 = ((x[pairs[:, 0]] - x[pairs[:, 1]]) ** 2).sum(axis=1)
    pairs = pairs[d2 < distance * distance]
    result: NDArray[np.intp] = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    return result
