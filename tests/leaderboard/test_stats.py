"""IQM, stratified-bootstrap intervals, probability of improvement and profiles, against rliable.

rliable (Agarwal et al., 2021) is the reference implementation; :mod:`leaderboard.stats`
must give the same point estimates to 1e-6 and intervals within the Monte Carlo error of two
independent bootstraps.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest
from scipy.stats import trim_mean

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # rliable's dependencies warn on import
    from rliable import library as rly
    from rliable import metrics as rly_metrics

from leaderboard import stats
from leaderboard.reports import stats_report, tables


def _iqm_of(scores: np.ndarray) -> np.ndarray:
    return np.array([rly_metrics.aggregate_iqm(scores)])


def _rs() -> np.random.RandomState:
    """A seeded generator for rliable, whose bootstrap (arch's) takes a legacy RandomState."""
    return np.random.RandomState(0)


def _quiet(call: Any) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch deprecates the RandomState it is given
        return call()


@pytest.mark.parametrize("shape", [(1, 1), (3, 1), (5, 1), (7, 1), (10, 1), (50, 1), (5, 3), (9, 4)])
def test_iqm_matches_rliable(shape: tuple[int, int]) -> None:
    scores = np.random.default_rng(sum(shape)).gamma(2.0, 3.0, size=shape)
    assert stats.iqm(scores) == pytest.approx(rly_metrics.aggregate_iqm(scores), abs=1e-6)
    assert stats.iqm_interval(scores, reps=50).point == pytest.approx(rly_metrics.aggregate_iqm(scores), abs=1e-6)


def test_iqm_of_five_seeds_is_the_mean_of_the_middle_three() -> None:
    assert stats.iqm([100.0, 1.0, 2.0, 3.0, -50.0]) == pytest.approx(2.0)


@pytest.mark.slow
def test_iqm_interval_agrees_with_rliables_stratified_bootstrap() -> None:
    scores = np.random.default_rng(3).normal(10.0, 2.0, size=(12, 3))
    point, ci = _quiet(lambda: rly.get_interval_estimates({"m": scores}, _iqm_of, reps=2000, random_state=_rs()))
    ours = stats.iqm_interval(scores)
    assert ours.point == pytest.approx(point["m"][0], abs=1e-6)
    width = ci["m"][1, 0] - ci["m"][0, 0]
    # Two bootstraps of 2000 and 10000 replicates: their percentile bounds differ by Monte Carlo error only.
    assert ours.low == pytest.approx(ci["m"][0, 0], abs=0.1 * width)
    assert ours.high == pytest.approx(ci["m"][1, 0], abs=0.1 * width)


def test_the_bootstrap_is_stratified_per_task() -> None:
    # Task 0 is constant: a stratified resample always holds 4 runs of it, so the pooled IQM
    # cannot move as far as a resample over all runs together would let it.
    scores = np.column_stack([np.zeros(4), np.arange(4.0) * 10])
    est = stats.iqm_interval(scores, reps=2000)
    assert est.low >= 0.0 and est.high <= 15.0
    assert stats.iqm_interval([4.0]) == stats.Interval(4.0, 4.0, 4.0)
    assert all(np.isnan(v) for v in (stats.iqm_interval([]).point, stats.iqm_interval([]).low))


def test_intervals_are_reproducible_and_follow_the_seed() -> None:
    scores = np.random.default_rng(0).normal(size=8)
    assert stats.iqm_interval(scores, seed=1) == stats.iqm_interval(scores, seed=1)
    assert stats.iqm_interval(scores, reps=500, seed=1) != stats.iqm_interval(scores, reps=500, seed=2)


@pytest.mark.parametrize("higher_is_better", [True, False])
def test_probability_of_improvement_matches_rliable(higher_is_better: bool) -> None:
    rng = np.random.default_rng(5)
    x, y = rng.integers(0, 6, size=(7, 3)).astype(float), rng.integers(0, 6, size=(5, 3)).astype(float)  # ties
    sign = 1.0 if higher_is_better else -1.0
    expected = rly_metrics.probability_of_improvement(sign * x, sign * y)
    got = stats.probability_of_improvement(x, y, higher_is_better=higher_is_better, reps=100)
    assert got.point == pytest.approx(expected, abs=1e-6)
    mirror = stats.probability_of_improvement(y, x, higher_is_better=higher_is_better, reps=100)
    assert got.point + mirror.point == pytest.approx(1.0)
    same = stats.probability_of_improvement(x, x, reps=100)
    assert same.point == pytest.approx(0.5)


@pytest.mark.slow
def test_probability_of_improvement_interval_agrees_with_rliable() -> None:
    rng = np.random.default_rng(8)
    x, y = rng.normal(0.3, 1.0, size=(10, 2)), rng.normal(0.0, 1.0, size=(10, 2))
    fn = lambda a, b: np.array([rly_metrics.probability_of_improvement(a, b)])  # noqa: E731
    point, ci = _quiet(lambda: rly.get_interval_estimates({"xy": [x, y]}, fn, reps=300, random_state=_rs()))
    ours = stats.probability_of_improvement(x, y)
    assert ours.point == pytest.approx(point["xy"][0], abs=1e-6)
    assert ours.low == pytest.approx(ci["xy"][0, 0], abs=0.05)
    assert ours.high == pytest.approx(ci["xy"][1, 0], abs=0.05)


def test_ragged_tasks_equal_the_matrix_form_on_a_matrix() -> None:
    rng = np.random.default_rng(2)
    x, y = rng.normal(size=(6, 3)), rng.normal(size=(4, 3))
    assert stats.probability_of_improvement_tasks(list(x.T), list(y.T)) == stats.probability_of_improvement(x, y)
    taus = np.linspace(-2, 2, 11)
    for a, b in zip(stats.score_distribution_tasks(list(x.T), taus), stats.score_distribution(x, taus), strict=True):
        np.testing.assert_array_equal(a, b)


def test_score_distribution_matches_rliables_performance_profile() -> None:
    scores = np.random.default_rng(4).normal(size=(9, 2))
    taus = np.linspace(-2.5, 2.5, 21)
    profiles, cis = rly.create_performance_profile({"m": scores}, taus, reps=500)
    frac, low, high = stats.score_distribution(scores, taus)
    np.testing.assert_allclose(frac, profiles["m"], atol=1e-6)
    np.testing.assert_allclose(low, cis["m"][0], atol=0.12)
    np.testing.assert_allclose(high, cis["m"][1], atol=0.12)
    lower, *_ = stats.score_distribution(scores, taus, higher_is_better=False)
    np.testing.assert_allclose(lower, [np.mean(scores < t) for t in taus], atol=1e-12)


def test_iqm_range_predicts_a_small_sample_and_is_wider_than_the_ci() -> None:
    scores = np.random.default_rng(6).normal(20.0, 4.0, size=40)
    ci = stats.iqm_interval(scores)
    low, high = stats.iqm_range(scores, 5)
    assert low < ci.low < ci.high < high
    # The range of a 5-seed IQM holds about 95% of independent 5-seed IQMs of the same law.
    draws = np.random.default_rng(7).normal(20.0, 4.0, size=(2000, 5))
    values = trim_mean(draws, stats.IQM_TRIM, axis=1)
    inside = np.mean((low <= values) & (values <= high))
    assert 0.88 < inside < 0.99


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: stats.iqm([[[1.0]]]), "scores must have shape"),
        (lambda: stats.iqm([1.0, np.nan]), "scores must be finite"),
        (lambda: stats.iqm_interval([1.0, 2.0], reps=0), "reps=0 is invalid"),
        (lambda: stats.iqm_interval([1.0, 2.0], confidence=1.5), "confidence=1.5 is invalid"),
        (lambda: stats.probability_of_improvement(np.ones((3, 2)), np.ones((3, 1))), "the same tasks"),
        (lambda: stats.probability_of_improvement_tasks([[1.0]], []), "tasks_y must hold at least one task"),
        (lambda: stats.iqm_range([1.0, 2.0], 0), "runs=0 is invalid"),
    ],
)
def test_bad_arguments_name_the_parameter(call: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()


def _records() -> list[dict[str, Any]]:
    rng = np.random.default_rng(11)
    out = []
    for scenario, policy, centre in [
        ("tracking", "apf", 5.0),
        ("tracking", "cbba", 12.0),
        ("coverage", "apf", 0.44),
        ("coverage", "lloyd", 0.50),
    ]:
        for seed in range(6):
            final = float(centre * (1 + 0.05 * rng.normal()))
            out.append(
                {
                    "scenario": scenario, "policy": policy, "coupling": None, "variant": None, "n_agents": 10,
                    "seed": seed, "steps": 120, "noise_sigma": 0.0, "dropout_rate": 0.0, "initial": 2 * final,
                    "final": final, "improvement": final, "policy_entropy_final": 1.0, "spatial_entropy": 0.4,
                    "voronoi_variance": 1.0, "path_length": 10.0,
                }
            )  # fmt: skip
    return out


def test_table1_csv_carries_the_iqm_and_the_names_of_results_jsonl() -> None:
    records = _records()
    md, csv, columns = tables.table1(records)
    assert tables.IQM_COLUMN in columns
    ours = [r for r in csv if r["Source"] == "spin-bench"]
    assert {(r["scenario"], r["method"]) for r in ours} == {(r["scenario"], r["policy"]) for r in records}
    for row in ours:
        finals = [r["final"] for r in records if (r["scenario"], r["policy"]) == (row["scenario"], row["method"])]
        est = stats.iqm_interval(finals)
        assert (row["iqm"], row["iqm_ci_low"], row["iqm_ci_high"]) == (est.point, est.low, est.high)
        assert row["iqm_ci_low"] <= row["iqm"] <= row["iqm_ci_high"]
    assert all(r["iqm"] is None for r in csv if r["Source"] == "paper")


def test_probability_of_improvement_follows_each_scenarios_direction(tmp_path: Any) -> None:
    records = _records()
    rows = {(r["scenario"], r["method_x"], r["method_y"]): r for r in stats_report.improvement_rows(records)}
    # APF's distance (5) is lower than CBBA's (12): lower is better on Tracking.
    assert rows[("tracking", "APF", "CBBA")]["probability"] == 1.0
    assert rows[("tracking", "CBBA", "APF")]["probability"] == 0.0
    # Lloyd's entropy (0.50) is higher than APF's (0.44): higher is better on Coverage.
    assert rows[("coverage", "Lloyd", "APF")]["probability"] == 1.0
    assert rows[("tracking", "APF", "CBBA")]["runs_x"] == 6 and ("coverage", "APF", "CBBA") not in rows
    written = stats_report.write_comparisons(records, tmp_path, figures=False)  # the CLI tests draw them
    assert [p.name for p in written] == ["probability_of_improvement.csv", "performance_profiles.csv"]
    assert all(p.stat().st_size > 0 for p in written)
    profile = [r for r in stats_report.profile_rows(records) if r["scenario"] == "tracking" and r["method"] == "APF"]
    assert len(profile) == stats_report.PROFILE_POINTS
    assert profile[0]["fraction"] == 0.0 and profile[-1]["fraction"] == 1.0  # from no episode below τ to all
