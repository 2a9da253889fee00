"""The leaderboard's guards from the rejecting side and its boundaries exactly on the line.

Each test here is written so that a realistic slip in the code it covers (a strict test made
non-strict, a guard removed, an off-by-one, a bootstrap that is no longer stratified) fails it:
values sit exactly on a threshold and one float step either side, statistics are read against
an independent reference on data that would expose a shortcut.
"""

from __future__ import annotations

import math
import re
import warnings
from typing import Any

import numpy as np
import pytest
from scipy.stats import binom

import spin_envs
from leaderboard import metrics as M
from leaderboard import safety, stats, verify
from leaderboard.evaluate import RECORD_METRICS, PolicyError, Rollout, record_problem, rollout, score

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # rliable's dependencies warn on import
    from rliable import library as rly
    from rliable import metrics as rly_metrics

HOLD = np.array([1.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)


# --- stats: the bootstrap is stratified -------------------------------------------------------


@pytest.mark.slow
def test_anti_correlated_tasks_keep_the_width_of_a_stratified_bootstrap() -> None:
    # Task 1 mirrors task 0 run by run: a bootstrap that drew the same run indices for both
    # tasks would always pool a set symmetric about 50, so its interval would collapse to a
    # point. Resampled independently per task (rliable's StratifiedBootstrap), it does not.
    first = np.random.default_rng(11).uniform(0.0, 100.0, size=12)
    scores = np.column_stack([first, 100.0 - first])
    ours = stats.iqm_interval(scores, reps=4000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        _, ci = rly.get_interval_estimates(
            {"m": scores},
            lambda s: np.array([rly_metrics.aggregate_iqm(s)]),
            reps=4000,
            random_state=np.random.RandomState(0),
        )
    reference = ci["m"][1, 0] - ci["m"][0, 0]
    assert reference > 5.0  # the data do spread the pooled IQM
    assert ours.high - ours.low == pytest.approx(reference, rel=0.15)
    assert ours.low < 50.0 < ours.high


def test_each_tasks_runs_are_drawn_independently() -> None:
    # Two identical tasks: with shared indices every replicate pools each value twice, so the
    # IQM's replicates are those of one task alone; independent draws average two resamples
    # and shrink the interval by about sqrt(2).
    task = np.random.default_rng(5).normal(0.0, 1.0, size=16)
    one = stats.iqm_interval(task, reps=6000)
    two = stats.iqm_interval(np.column_stack([task, task]), reps=6000)
    ratio = (one.high - one.low) / (two.high - two.low)
    assert 1.2 < ratio < 1.7


# --- verify: the chance of the better flags, and the fresh seeds --------------------------------


@pytest.mark.parametrize(("better", "cells"), [(0, 1), (1, 1), (1, 6), (2, 6), (3, 6), (6, 6), (4, 40)])
@pytest.mark.parametrize("confidence", [0.9, 0.95])
def test_the_chance_of_better_flags_is_the_binomial_upper_tail(better: int, cells: int, confidence: float) -> None:
    tail = (1.0 - confidence) / 2.0
    # P(X >= k), summed term by term: independent of scipy's survival function.
    by_hand = sum(math.comb(cells, j) * tail**j * (1.0 - tail) ** (cells - j) for j in range(better, cells + 1))
    got = verify.chance_of_better_flags(better, cells, confidence)
    assert got == pytest.approx(by_hand, rel=1e-12)
    assert got == pytest.approx(float(binom.sf(better - 1, cells, tail)), rel=1e-12)


def test_the_chance_of_better_flags_at_its_ends() -> None:
    assert verify.chance_of_better_flags(0, 5) == 1.0  # at least zero flags: certain
    assert verify.chance_of_better_flags(1, 1) == pytest.approx(0.025)
    assert verify.chance_of_better_flags(2, 2) == pytest.approx(0.025**2)
    assert math.isnan(verify.chance_of_better_flags(0, 0))
    with pytest.raises(ValueError, match=re.escape("better=3 is invalid: expected an integer in [0, cells=2]")):
        verify.chance_of_better_flags(3, 2)
    with pytest.raises(ValueError, match=re.escape("better=-1 is invalid: expected an integer in [0, cells=2]")):
        verify.chance_of_better_flags(-1, 2)


def test_fresh_seeds_are_distinct_and_avoid_the_excluded_ones(monkeypatch: pytest.MonkeyPatch) -> None:
    low, high = verify.FRESH_SEED_RANGE
    draws = iter([5, 5, 0, 1, 7, 5, 9, 3, 8])
    monkeypatch.setattr(verify.secrets, "randbelow", lambda bound: next(draws))
    seeds = verify.draw_fresh_seeds(4, exclude=[low + 0, low + 1])
    assert seeds == [low + 5, low + 7, low + 9, low + 3]
    assert all(low <= s < high for s in seeds)


def test_verify_config_refuses_bad_values() -> None:
    with pytest.raises(ValueError, match=re.escape("fresh=1 is invalid: expected an integer >= 2")):
        verify.VerifyConfig("apf", fresh=1)
    assert verify.VerifyConfig("apf", fresh=2).fresh == 2  # the boundary itself is accepted
    with pytest.raises(ValueError, match=re.escape("public_seeds is invalid: expected at least one seed")):
        verify.VerifyConfig("apf", public_seeds=())
    for bad in (0.0, 1.0):
        with pytest.raises(ValueError, match=re.escape(f"confidence={bad!r} is invalid: expected a number in (0, 1)")):
            verify.VerifyConfig("apf", confidence=bad)


# --- records: the one legitimate infinity ------------------------------------------------------


def _record(n_agents: int, **metrics: float) -> dict[str, Any]:
    record: dict[str, Any] = {"n_agents": n_agents, "steps": 3, **dict.fromkeys(RECORD_METRICS, 1.0)}
    record.update(metrics)
    return record


@pytest.mark.parametrize("name", ["min_distance", "min_distance_episode", "min_separation"])
def test_an_infinite_distance_is_legitimate_for_one_agent_only(name: str) -> None:
    assert record_problem(_record(1, **{name: math.inf})) is None
    for n in (2, 10):
        assert record_problem(_record(n, **{name: math.inf})) == f"metrics {name}=inf are not finite numbers"
    assert record_problem(_record(1, **{name: -math.inf})) == f"metrics {name}=-inf are not finite numbers"
    assert record_problem(_record(1, **{name: math.nan})) == f"metrics {name}=nan are not finite numbers"


def test_no_other_metric_may_be_infinite_even_for_one_agent() -> None:
    assert record_problem(_record(1, final=math.inf)) == "metrics final=inf are not finite numbers"
    assert record_problem(_record(1, overlaps=True)) == "metrics overlaps=True are not finite numbers"
    many = _record(3, initial=math.nan, final=math.nan, p90=math.nan, mad=math.nan, path_length=math.nan)
    assert record_problem(many) == "metrics initial=nan, final=nan, p90=nan, mad=nan … are not finite numbers"
    assert record_problem({"n_agents": True, "steps": 3}) == "it has no valid n_agents or steps"


# --- safety: strict thresholds, exactly on the line --------------------------------------------


def test_a_pair_exactly_at_the_overlap_threshold_does_not_overlap() -> None:
    threshold = 2.0 * 2.0 - safety.TOLERANCE
    traj = np.zeros((2, 2, 2))
    traj[1, 1] = [threshold, 0.0]  # distance exactly the threshold: not an overlap
    assert safety.overlap_events(traj, 2.0) == 0
    assert safety.overlap_fraction(traj, 2.0) == 0.0
    traj[1, 1] = [np.nextafter(threshold, 0.0), 0.0]  # one float step closer: an overlap
    assert safety.overlap_events(traj, 2.0) == 1
    assert safety.overlap_fraction(traj, 2.0) == 1.0
    traj[1, 1] = [np.nextafter(threshold, 9.0), 0.0]
    assert safety.overlap_events(traj, 2.0) == 0


def test_wall_contact_exactly_at_its_reach() -> None:
    reach = 2.0 - safety.TOLERANCE
    traj = np.full((2, 1, 2), 50.0)
    for x, contacts in [(reach, 0), (np.nextafter(reach, 0.0), 1), (np.nextafter(reach, 9.0), 0)]:
        traj[1, 0] = [x, 50.0]
        assert safety.wall_contacts(traj, 100.0, 2.0) == contacts, x
    traj[1, 0] = [50.0, 100.0 - reach]
    assert safety.wall_contacts(traj, 100.0, 2.0) == 0
    traj[1, 0] = [50.0, np.nextafter(100.0 - reach, 200.0)]
    assert safety.wall_contacts(traj, 100.0, 2.0) == 1


# --- the evaluator: self-reported entropies, and the start's Lloyd cost ------------------------


class _Reporting:
    """Holds still and reports a given behaviour entropy or distribution."""

    def __init__(self, entropy: Any = None, distribution: Any = None) -> None:
        if entropy is not None:
            self.behaviour_entropy = lambda: entropy
        if distribution is not None:
            self.behaviour_distribution = lambda: distribution

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs: dict[str, Any]) -> dict[str, np.ndarray]:
        return {agent: HOLD for agent in obs}


def _env() -> Any:
    return spin_envs.make("spin/Tracking-v0", n_agents=3, max_cycles=4)


def test_a_negative_behaviour_entropy_is_refused() -> None:
    message = "policy 'p': behaviour_entropy() must return N finite values >= 0"
    for bad in ([0.1, -1e-12, 0.2], [0.1, np.nan, 0.2], [0.1, 0.2], [np.inf, 0.0, 0.0]):
        with pytest.raises(PolicyError, match=re.escape(message)):
            rollout(_env(), _Reporting(entropy=bad), 0, steps=2, who="p")
    run = rollout(_env(), _Reporting(entropy=[0.0, 0.0, 0.3]), 0, steps=2, who="p")  # exactly zero is fine
    assert run.entropies == pytest.approx([0.1, 0.1])


def test_a_negative_behaviour_distribution_is_refused() -> None:
    message = "policy 'p': behaviour_distribution() must return finite non-negative (N, K) rows"
    bad_rows = [[0.5, 0.5], [1.0, 0.0], [1.5, -0.5]]
    for bad in (bad_rows, [[0.5, 0.5], [1.0, 0.0]], [[0.5, np.nan], [1.0, 0.0], [1.0, 0.0]]):
        with pytest.raises(PolicyError, match=re.escape(message)):
            rollout(_env(), _Reporting(distribution=bad), 0, steps=1, who="p")
    run = rollout(_env(), _Reporting(distribution=[[0.5, 0.5], [1.0, 0.0], [0.0, 1.0]]), 0, steps=1, who="p")
    assert run.entropies[0] == pytest.approx(math.log(2.0) / 3.0)


def test_the_initial_lloyd_cost_is_the_starts() -> None:
    rng = np.random.default_rng(2)
    start = rng.uniform(0.0, 10.0, size=(6, 2))  # crowded in one corner: a large Lloyd cost
    spread = rng.uniform(0.0, 100.0, size=(6, 2))
    positions = np.stack([start, spread, spread])
    targets = np.tile(np.array([[50.0, 50.0]]), (3, 1, 1))
    zeros = np.zeros(2)
    run = Rollout(positions, targets, zeros, zeros, zeros)
    record = score(run, "tracking", arena_size=100.0)
    assert record["lloyd_cost_initial"] == M.lloyd_cost(start, 100.0)
    assert record["lloyd_cost"] == M.lloyd_cost(spread, 100.0)
    assert record["lloyd_cost_initial"] > 2.0 * record["lloyd_cost"]
    assert record["initial"] == pytest.approx(np.linalg.norm(start - 50.0, axis=1).mean())
