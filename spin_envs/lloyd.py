"""The Lloyd (locational) coverage cost and the Voronoi centroids that lower it: one lattice for every measurement.

``H = mean_q min_i ‖q − x_i‖²`` over the points ``q`` of an arena lattice
(:func:`~spin_envs.scenarios.base.arena_lattice`, ``linspace(0, L, P)`` per axis, boundaries
included) is the coverage cost that Lloyd's algorithm descends. :func:`lloyd_cost` measures
it on :data:`LLOYD_LATTICE` points per axis, for every scorer alike: the leaderboard's
evaluator (``lloyd_cost`` in each record) and the trainer's evaluation seeds. The Lloyd
controller and the trainer's centroid credit move agents towards :func:`voronoi_centroids`.

Coverage's shaped reward is a training signal, not this measurement: it evaluates ``H`` in
the batched world on its own, coarser config lattice
(:attr:`~spin_envs.config.CoverageConfig.lloyd_lattice`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from spin_envs.scenarios.base import arena_lattice

__all__ = ["LLOYD_LATTICE", "centroids_of_cells", "lloyd_cost", "voronoi_centroids"]

FloatArray = NDArray[np.float64]

#: Lattice points per axis of the measured Lloyd cost (64 × 64 points over the arena).
LLOYD_LATTICE = 64


def lloyd_cost(positions: NDArray[np.floating], arena_size: float = 100.0, lattice: int = LLOYD_LATTICE) -> float:
    """Lloyd coverage cost ``H``: mean over the arena lattice of the squared distance to the nearest agent.

    Args:
        positions: ``(N, 2)`` agent positions, ``N >= 1``.
        arena_size: Arena side ``L``.
        lattice: Lattice points per axis, ``>= 2``.

    Returns:
        ``mean_q min_i ‖q − x_i‖²``; lower is better.
    """
    points = arena_lattice(arena_size, lattice)
    dist, _ = cKDTree(np.asarray(positions, dtype=np.float64)).query(points, k=1)
    return float(np.mean(np.asarray(dist, dtype=np.float64) ** 2))


def voronoi_centroids(positions: FloatArray, points: FloatArray, log_density: FloatArray | None = None) -> FloatArray:
    """Density-weighted centroids of the Voronoi cells, sampled on ``points``.

    Args:
        positions: ``(N, 2)`` agent positions (the generators).
        points: ``(Q, 2)`` sample points of the region (the arena clips the cells).
        log_density: ``(Q,)`` log-density at the points; ``None`` is uniform.

    Returns:
        centroids: ``(N, 2)``; an agent whose cell holds no point keeps its position.
    """
    _, owner = cKDTree(positions).query(points, k=1)
    return centroids_of_cells(positions, points, np.asarray(owner, dtype=np.intp), log_density)


def centroids_of_cells(
    positions: FloatArray, points: FloatArray, owner: NDArray[np.intp], log_density: FloatArray | None = None
) -> FloatArray:
    """:func:`voronoi_centroids` from the nearest agent ``owner`` ``(Q,)`` of every point."""
    n = len(positions)
    if log_density is None:
        w = np.ones(len(points))
    else:
        # Normalise per cell so that cells where the density underflows keep a centroid.
        cell_max = np.full(n, -np.inf)
        np.maximum.at(cell_max, owner, log_density)
        w = np.exp(log_density - cell_max[owner])
    mass = np.bincount(owner, w, n)
    sx = np.bincount(owner, w * points[:, 0], n)
    sy = np.bincount(owner, w * points[:, 1], n)
    has = mass > 0
    out = positions.astype(np.float64, copy=True)
    out[has] = np.stack([sx[has], sy[has]], axis=1) / mass[has, None]
    return out
