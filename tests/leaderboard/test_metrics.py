"""Metrics against hand-computed cases, plain-loop references and the prototype's traces."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from leaderboard.evaluation import metrics as m

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden_prototype_n10.npz"


# ----------------------------------------------------------------------------- references


def loop_nearest(points: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest agent by a Python loop; strict ``<`` keeps the lowest index on ties."""
    dist = np.empty(len(points))
    owner = np.empty(len(points), dtype=int)
    for p, q in enumerate(points):
        best, best_i = math.inf, -1
        for i, x in enumerate(positions):
            d = math.sqrt((q[0] - x[0]) ** 2 + (q[1] - x[1]) ** 2)
            if d < best:
                best, best_i = d, i
        dist[p], owner[p] = best, best_i
    return dist, owner


def loop_lattice(arena: float, lattice: int) -> np.ndarray:
    axis = [arena * k / (lattice - 1) for k in range(lattice)]
    return np.array([(x, y) for x in axis for y in axis])


positions_strategy = st.integers(1, 40).flatmap(
    lambda n: arrays(np.float64, (n, 2), elements=st.floats(0.0, 100.0, allow_nan=False))
)


# ----------------------------------------------------------------------------- task metrics


def test_mean_target_distance_by_hand() -> None:
    pos = np.array([[3.0, 4.0], [0.0, 0.0], [6.0, 8.0]])
    assert m.mean_target_distance(pos, [0.0, 0.0]) == pytest.approx(5.0)
    assert m.mean_target_distance(pos, [[0.0, 0.0]]) == pytest.approx(5.0)
    with pytest.raises(ValueError, match="target must have shape"):
        m.mean_target_distance(pos, np.zeros((2, 2)))


def test_nearest_goal_distance_by_hand() -> None:
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 9.0]])
    goals = np.array([[0.0, 1.0], [10.0, 10.0]])
    np.testing.assert_allclose(m.per_agent_nearest_goal_distance(pos, goals), [1.0, 10.0, 1.0])
    assert m.mean_nearest_goal_distance(pos, goals) == pytest.approx(4.0)
    np.testing.assert_array_equal(m.goal_balance(pos, goals), [1, 2])  # (10, 0) is 10 from goal 1


@pytest.mark.parametrize(
    ("scenario", "finals"),
    [("tracking", (12.355, 19.014, 10.254)), ("multi_goal", (6.728, 6.761, 6.747))],
)
def test_task_metric_matches_prototype_traces(scenario: str, finals: tuple[float, ...]) -> None:
    golden = np.load(GOLDEN)
    for trial, expected in enumerate(finals):
        pos = golden[f"{scenario}_spin_trial{trial}_positions"][-1]
        targets = golden[f"{scenario}_spin_trial{trial}_targets"][-1]
        assert m.task_metric(scenario, pos, targets) == pytest.approx(expected, abs=5e-4)


def test_spatial_entropy_extremes() -> None:
    distinct = np.column_stack([np.arange(10) * 10.0 + 5.0, np.full(10, 5.0)])
    assert m.spatial_entropy(distinct) == math.log(10) / math.log(100)
    assert m.spatial_entropy(np.full((7, 2), 33.0)) == 0.0
    assert m.task_metric("coverage", distinct, np.zeros((9, 2))) == math.log(10) / math.log(100)


def test_spatial_entropy_far_wall_goes_in_last_cell() -> None:
    # (100, 100) and (95, 95) share the last cell; (0, 0) has the first.
    pos = np.array([[100.0, 100.0], [95.0, 95.0], [0.0, 0.0], [0.0, 0.0]])
    assert m.spatial_entropy(pos) == pytest.approx(math.log(2) / math.log(100))
    # Scaled arena: the same layout, scaled, gives the same entropy.
    assert m.spatial_entropy(pos * 2.0, arena_size=200.0) == pytest.approx(m.spatial_entropy(pos))


def test_voronoi_variance_of_symmetric_layout_is_exactly_zero() -> None:
    # 32 lattice points per axis and none at 50 (it falls between points 15 and 16), so each
    # quadrant owns exactly 16 × 16 points.
    pos = np.array([[25.0, 25.0], [25.0, 75.0], [75.0, 25.0], [75.0, 75.0]])
    areas = m.voronoi_areas(pos)
    np.testing.assert_array_equal(areas, np.full(4, 256 * (100 / 31) ** 2))
    assert m.voronoi_area_variance(pos) == 0.0


@pytest.mark.parametrize(
    "pos",
    [
        np.array([[10.0, 10.0], [12.0, 80.0], [55.0, 40.0], [90.0, 95.0], [91.0, 94.0]]),
        # On the diagonal x = y both agents are exactly equidistant: lowest index wins.
        np.array([[25.0, 75.0], [75.0, 25.0]]),
        np.random.default_rng(3).uniform(0, 100, (13, 2)),
    ],
)
def test_voronoi_matches_loop_reference(pos: np.ndarray) -> None:
    _, owner = loop_nearest(loop_lattice(100.0, 32), pos)
    counts = np.array([np.sum(owner == i) for i in range(len(pos))], dtype=float)
    areas = counts * (100 / 31) ** 2
    np.testing.assert_array_equal(m.voronoi_areas(pos), areas)
    mean = sum(areas) / len(areas)
    variance = sum((a - mean) ** 2 for a in areas) / len(areas)
    assert m.voronoi_area_variance(pos) == pytest.approx(variance, rel=1e-12)


def test_voronoi_agent_without_points_has_zero_area() -> None:
    pos = np.array([[50.0, 50.0], [50.0, 50.0]])  # the duplicate owns nothing
    np.testing.assert_array_equal(m.voronoi_areas(pos, lattice=8), [64 * (100 / 7) ** 2, 0.0])


# ----------------------------------------------------------------------------- behaviour


def test_policy_entropy_by_hand() -> None:
    assert m.policy_entropy(np.full((4, 5), 0.2)) == pytest.approx(math.log(5), abs=1e-15)
    assert m.policy_entropy(np.eye(5)) == 0.0
    half = np.array([[0.5, 0.5, 0.0, 0.0, 0.0]])
    assert m.policy_entropy(half) == pytest.approx(math.log(2))
    # Unnormalised rows are normalised; an all-zero row reads as uniform.
    assert m.policy_entropy(np.array([[2.0, 2.0, 0, 0, 0], [0, 0, 0, 0, 0]])) == pytest.approx(
        (math.log(2) + math.log(5)) / 2
    )


def test_action_as_distribution() -> None:
    actions = np.array([[0.0, 1.0, 0.0, 3.0, 0.0], [0.0] * 5, [-1.0, 1.0, 0, 0, 0]])
    dist = m.action_as_distribution(actions)
    np.testing.assert_allclose(dist, [[0, 0.25, 0, 0.75, 0], [0.2] * 5, [0, 1, 0, 0, 0]])
    with pytest.raises(ValueError, match="actions must be finite"):
        m.action_as_distribution(np.full((1, 5), np.nan))


def test_path_length_of_straight_line() -> None:
    steps = np.linspace(0.0, 1.0, 11)[:, None] * np.array([3.0, 4.0])  # 5 units in 10 steps
    traj = np.stack([steps, steps + 10.0, np.zeros_like(steps)], axis=1)  # (11, 3, 2)
    assert m.path_length(traj) == pytest.approx((5.0 + 5.0 + 0.0) / 3)
    assert m.path_length(traj[:1]) == 0.0
    with pytest.raises(ValueError, match="trajectory must have shape"):
        m.path_length(np.zeros((5, 2)))


def test_p90_and_mad_by_hand() -> None:
    p90, mad = m.p90_and_mad(np.arange(1.0, 11.0))
    assert p90 == pytest.approx(9.1)  # rank 0.9 · 9 = 8.1 → 9 + 0.1 · (10 − 9)
    assert mad == pytest.approx(2.5)  # |d − 5.5| sums to 25 over 10
    assert m.p90_and_mad([4.0]) == (4.0, 0.0)


# ----------------------------------------------------------------------------- beyond the paper


@pytest.mark.parametrize("seed", [0, 1])
def test_lloyd_cost_and_coverage_ratio_match_loops(seed: int) -> None:
    pos = np.random.default_rng(seed).uniform(0, 40, (6, 2))
    dist, _ = loop_nearest(loop_lattice(40.0, 9), pos)
    assert m.lloyd_cost(pos, 40.0, lattice=9) == pytest.approx(sum(d * d for d in dist) / len(dist))
    expected = sum(d <= 7.0 for d in dist) / len(dist)
    assert m.coverage_ratio(pos, 40.0, radius=7.0, lattice=9) == pytest.approx(expected)


def test_coverage_ratio_extremes() -> None:
    assert m.coverage_ratio([[50.0, 50.0]], radius=200.0) == 1.0
    assert m.coverage_ratio([[50.0, 50.0]], radius=0.1, lattice=4) == 0.0


def test_min_distance_and_overlaps_match_brute_force() -> None:
    rng = np.random.default_rng(7)
    pos = rng.uniform(0, 30, (25, 2))
    gaps = [np.linalg.norm(pos[i] - pos[j]) for i in range(25) for j in range(i + 1, 25)]
    assert m.min_pairwise_distance(pos) == pytest.approx(min(gaps))
    assert m.overlap_count(pos, 4.0) == sum(g < 4.0 - 1e-6 for g in gaps)
    assert m.min_pairwise_distance([[1.0, 2.0]]) == math.inf
    # A pair at exactly the minimum distance, or within the tolerance, is not an overlap.
    assert m.overlap_count([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0 - 1e-7]]) == 0
    assert m.overlap_count([[0.0, 0.0], [3.9, 0.0]]) == 1


def test_steps_to_fraction() -> None:
    trace = np.array([10.0, 8.0, 4.0, 1.5, 1.0, 1.0])  # improvement 9; 90% is 8.1
    assert m.steps_to_fraction(trace) == 3
    assert m.steps_to_fraction(trace, fraction=0.5) == 2
    assert m.steps_to_fraction(-trace, higher_is_better=True) == 3
    assert m.steps_to_fraction([1.0, 2.0, 3.0]) == 0  # got worse: nothing to reach
    assert m.steps_to_fraction([5.0]) == 0
    with pytest.raises(ValueError, match="fraction must be in"):
        m.steps_to_fraction(trace, fraction=0.0)


# ----------------------------------------------------------------------------- dispatch, errors


def test_scenario_dispatch() -> None:
    pos = np.array([[0.0, 0.0], [0.0, 10.0]])
    anchors = np.array([[0.0, 1.0], [0.0, 7.0], [50.0, 50.0]])
    np.testing.assert_allclose(m.task_distances("coverage", pos, anchors), [1.0, 3.0])
    np.testing.assert_allclose(m.task_distances("tracking", pos, [[0.0, 4.0]]), [4.0, 6.0])
    assert m.task_metric("multi_goal", pos, anchors) == pytest.approx(2.0)
    assert m.SCENARIOS[:3] == ("tracking", "coverage", "multi_goal")  # then any registered later
    assert [m.higher_is_better(s) for s in m.SCENARIOS[:3]] == [False, True, False]
    assert m.improvement("tracking", 10.0, 4.0) == 6.0
    assert m.improvement("coverage", 0.4, 0.5) == pytest.approx(0.1)
    for call in (
        lambda: m.task_metric("dispersion", pos, anchors),
        lambda: m.task_distances("Tracking", pos, anchors),
        lambda: m.higher_is_better("goal"),
    ):
        with pytest.raises(ValueError, match="'tracking', 'coverage', 'multi_goal'"):
            call()
    # The scenario's own metric: Tracking's distance is to the nearest target point, as Coverage's.
    np.testing.assert_allclose(m.task_distances("tracking", pos, anchors), [1.0, 3.0])
    assert m.task_metric("spin/MultiGoal-v0", pos, anchors) == m.task_metric("multi_goal", pos, anchors)
    with pytest.raises(ValueError, match="targets must be an array of shape"):
        m.task_distances("tracking", pos, [0.0, 4.0, 1.0])


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: m.spatial_entropy(np.zeros((3, 3))), "positions must be an array of shape"),
        (lambda: m.spatial_entropy(np.zeros((0, 2))), "positions must be an array of shape"),
        (lambda: m.spatial_entropy([[np.nan, 1.0]]), "positions must be finite"),
        (lambda: m.spatial_entropy([[1.0, 1.0]], arena_size=0.0), "arena_size must be"),
        (lambda: m.spatial_entropy([[1.0, 1.0]], bins=1), "bins must be an integer >= 2"),
        (lambda: m.voronoi_areas([[1.0, 1.0]], lattice=1.5), "lattice must be an integer"),
        (lambda: m.coverage_ratio([[1.0, 1.0]], radius=-1.0), "radius must be"),
        (lambda: m.overlap_count([[1.0, 1.0]], tol=-1.0), "tol must be"),
        (lambda: m.p90_and_mad([]), "distances must have shape"),
    ],
)
def test_errors_name_the_parameter(call, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()


# ----------------------------------------------------------------------------- properties


@settings(max_examples=40, deadline=None)
@given(positions_strategy)
def test_spatial_entropy_bounds(pos: np.ndarray) -> None:
    value = m.spatial_entropy(pos)
    assert 0.0 <= value <= math.log(min(len(pos), 100)) / math.log(100) + 1e-12


@settings(max_examples=40, deadline=None)
@given(positions_strategy)
def test_voronoi_counts_cover_the_lattice(pos: np.ndarray) -> None:
    areas = m.voronoi_areas(pos)
    counts = areas / (100 / 31) ** 2
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert int(np.round(counts).sum()) == 32 * 32
    assert np.all(areas >= 0)
    assert m.voronoi_area_variance(pos) == pytest.approx(np.var(areas))


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 12), st.just(5)), elements=st.floats(0, 1)))
def test_policy_entropy_bounds(dist: np.ndarray) -> None:
    assert 0.0 <= m.policy_entropy(dist) <= math.log(5) + 1e-12


@settings(max_examples=30, deadline=None)
@given(positions_strategy)
def test_nearest_agent_matches_dense_argmin(pos: np.ndarray) -> None:
    points = m.arena_lattice(100.0, 9)
    dense = np.linalg.norm(points[:, None, :] - pos[None, :, :], axis=-1)
    dist, owner = m.nearest_agent(points, pos)
    np.testing.assert_allclose(dist, dense.min(axis=1), atol=1e-9)
    np.testing.assert_allclose(dense[np.arange(len(points)), owner], dense.min(axis=1), atol=1e-9)
    assert 0.0 <= m.coverage_ratio(pos, lattice=9) <= 1.0
    assert m.lloyd_cost(pos, lattice=9) == pytest.approx(np.mean(dense.min(axis=1) ** 2))
