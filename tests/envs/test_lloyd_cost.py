"""The Lloyd cost and the Voronoi centroids of :mod:`spin_envs.lloyd`, against plain loops."""

from __future__ import annotations

import numpy as np
import pytest

from spin_envs.lloyd import centroids_of_cells, lloyd_cost, voronoi_centroids


def _naive_centroids(positions: np.ndarray, points: np.ndarray, density: np.ndarray) -> np.ndarray:
    out = positions.copy()
    for i in range(len(positions)):
        mine = [q for q in range(len(points)) if np.argmin(((points[q] - positions) ** 2).sum(axis=1)) == i]
        if mine:
            w = density[mine]
            out[i] = (w[:, None] * points[mine]).sum(axis=0) / w.sum()
    return out


def test_lloyd_cost_is_the_mean_squared_distance_to_the_nearest_agent() -> None:
    pos = np.array([[10.0, 10.0], [70.0, 40.0]])
    axis = np.linspace(0.0, 100.0, 5)
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    expected = np.mean([min(((q - p) ** 2).sum() for p in pos) for q in grid])
    assert lloyd_cost(pos, 100.0, lattice=5) == pytest.approx(expected, rel=1e-12)


def test_centroids_match_a_plain_loop_with_a_density() -> None:
    rng = np.random.default_rng(3)
    pos, pts = rng.uniform(0, 10, (5, 2)), rng.uniform(0, 10, (200, 2))
    log_density = rng.normal(0.0, 2.0, 200)
    got = voronoi_centroids(pos, pts, log_density)
    np.testing.assert_allclose(got, _naive_centroids(pos, pts, np.exp(log_density)), rtol=1e-10)


def test_an_agent_whose_cell_holds_no_point_keeps_its_position() -> None:
    pos = np.array([[1.0, 1.0], [1.0, 1.0], [50.0, 50.0]])  # the second shares the first's cell and loses every tie
    pts = np.array([[0.0, 0.0], [2.0, 2.0], [49.0, 49.0]])
    got = voronoi_centroids(pos, pts)
    assert np.all(np.isfinite(got))
    np.testing.assert_array_equal(got[1], pos[1])
    np.testing.assert_allclose(got[[0, 2]], [[1.0, 1.0], [49.0, 49.0]])


def test_a_cell_whose_density_underflows_still_gets_its_weighted_centroid() -> None:
    pos = np.array([[0.0, 0.0], [10.0, 0.0]])
    pts = np.array([[-1.0, 0.0], [1.0, 0.0], [9.0, 0.0], [12.0, 0.0]])
    owner = np.array([0, 0, 1, 1], np.intp)
    # The second cell's log-density is ~2000 below the first's: exp() of it relative to the
    # overall maximum is 0, relative to its own cell's maximum it is not.
    log_density = np.array([0.0, 0.0, -2000.0, -2000.0 + np.log(3.0)])
    got = centroids_of_cells(pos, pts, owner, log_density)
    np.testing.assert_allclose(got[1], [(9.0 * 1 + 12.0 * 3) / 4, 0.0], rtol=1e-12)
    np.testing.assert_allclose(got[0], [0.0, 0.0], atol=1e-12)
