"""Collision-safety metrics against naive loops, in the evaluator's records, the tables and the stress figure."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from leaderboard.evaluation import safety
from leaderboard.evaluation.evaluate import RECORD_METRICS, EpisodeSpec, record_problem, run_episode
from leaderboard.reports import figures
from leaderboard.reports.tables import robustness_table, scaling_table, stress_cells, stress_table, table1


def naive(trajectory: np.ndarray, radius: float, side: float) -> dict[str, float]:
    """The four metrics by plain loops over the post-step states, pairs and agents."""
    events, touched, walls, closest = 0, 0, 0, np.inf
    steps, n = trajectory.shape[0] - 1, trajectory.shape[1]
    for p in trajectory[1:]:
        hit = set()
        for i, j in itertools.combinations(range(n), 2):
            d = float(np.hypot(*(p[i] - p[j])))
            closest = min(closest, d)
            if d < 2 * radius - safety.TOLERANCE:
                events += 1
                hit |= {i, j}
        touched += len(hit)
        for x, y in p:
            walls += min(x, y, side - x, side - y) < radius - safety.TOLERANCE
    return {
        "overlap_events": events,
        "overlap_fraction": touched / (n * steps),
        "min_separation": closest,
        "wall_contacts": walls,
    }


@pytest.mark.parametrize("seed", range(4))
def test_metrics_match_naive_loops(seed: int) -> None:
    rng = np.random.default_rng(seed)
    traj = rng.uniform(0.0, 30.0, size=(6, 12, 2))
    traj[2, 3] = traj[2, 4] + [1.0, 0.0]  # a sure overlap
    traj[3, 0] = [0.0, 15.0]  # a sure wall contact
    ref = naive(traj, 2.0, 30.0)
    assert ref["overlap_events"] >= 1 and ref["wall_contacts"] >= 1
    assert safety.overlap_events(traj, 2.0) == ref["overlap_events"]
    assert safety.overlap_fraction(traj, 2.0) == pytest.approx(ref["overlap_fraction"])
    assert safety.min_separation(traj) == pytest.approx(ref["min_separation"])
    assert safety.wall_contacts(traj, 30.0, 2.0) == ref["wall_contacts"]


def test_the_start_is_not_counted_and_contact_is_strict() -> None:
    traj = np.zeros((2, 2, 2))
    traj[0] = [[50.0, 50.0], [50.5, 50.0]]  # overlapping at the start: the env's, not the policy's
    traj[1] = [[50.0, 50.0], [54.0, 50.0]]  # exactly touching: no overlap
    assert safety.overlap_events(traj, 2.0) == 0 and safety.overlap_fraction(traj, 2.0) == 0.0
    assert safety.min_separation(traj) == pytest.approx(4.0)
    assert safety.min_separation(np.zeros((3, 1, 2))) == np.inf
    assert safety.overlap_events(traj, 0.0) == 0  # point agents never touch


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match=r"trajectory must have shape \(T \+ 1, N, 2\)"):
        safety.overlap_events(np.zeros((1, 3, 2)))
    with pytest.raises(ValueError, match="body_radius=-1.0 is invalid"):
        safety.wall_contacts(np.zeros((2, 3, 2)), 100.0, -1.0)


def test_records_carry_the_metrics_and_the_tables_show_them() -> None:
    records = [run_episode(EpisodeSpec("coverage", "apf", 30, seed, 15, variant=None)) for seed in (0, 1)] + [
        run_episode(EpisodeSpec("coverage", "lloyd", 30, 0, 15))
    ]
    for r in records:
        assert record_problem(r) is None
        assert set(safety.SAFETY_METRICS) <= set(RECORD_METRICS)
        assert 0.0 <= r["overlap_fraction"] <= 1.0 and r["min_separation"] > 0
        assert r["overlap_events"] >= 0 and r["wall_contacts"] >= 0
    # The record's values are the metrics of its own final state and none other.
    assert records[0]["min_separation"] <= records[0]["min_distance"] + 1e-12
    headers = list(safety.SAFETY_COLUMNS.values())
    for build in (table1, stress_table, robustness_table, scaling_table):
        md, csv, columns = build(records)
        assert columns[-len(headers) :] == headers
        ours = [row for row in md if row.get("Source", "spin-bench") == "spin-bench"]
        assert all(row[h] is not None for row in ours for h in headers)
        apf = next(row for row in csv if row.get("Method") == "APF")
        expected = np.mean([r["overlap_events"] for r in records[:2]])
        assert apf["overlap_events_mean"] == pytest.approx(expected)
        assert apf["min_separation_min"] == min(r["min_separation"] for r in records[:2])
    assert "wall_contacts_mean" in stress_cells(records)[0]


def test_overlap_figure_is_written(tmp_path) -> None:
    records = [run_episode(EpisodeSpec("tracking", "apf", n, 0, 10)) for n in (10, 40)]
    path = figures.overlap_figure(records, tmp_path / "overlaps.png")
    assert path.is_file() and path.stat().st_size > 1000
