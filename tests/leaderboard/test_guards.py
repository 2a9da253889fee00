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
from leaderboard import stats
from leaderboard.evaluate import RECORD_METRICS, PolicyError, Rollout, record_problem, rollout, score
from leaderboard.evaluation import metrics as M
from leaderboard.evaluation import safety
from leaderboard.evaluation.evaluate import DISTRIBUTION_TOL
from leaderboard.studies import verify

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
            reps=1000,
            random_state=np.random.RandomState(0),
        )
    reference = ci["m"][1, 0] - ci["m"][0, 0]
    assert reference > 5.0  # the data do spread the pooled IQM
    assert ours.high - ours.low == pytest.approx(reference, rel=0.2)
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
    values = "policy 'p': behaviour_distribution() must return finite values >= 0"
    shape = "policy 'p': behaviour_distribution() must return (N, K) rows, got shape (2, 2)"
    for bad, message in (
        ([[0.5, 0.5], [1.0, 0.0], [1.5, -0.5]], values),
        ([[0.5, 0.5], [1.0, 0.0]], shape),
        ([[0.5, np.nan], [1.0, 0.0], [1.0, 0.0]], values),
    ):
        with pytest.raises(PolicyError, match=f"^{re.escape(message)}$"):
            rollout(_env(), _Reporting(distribution=bad), 0, steps=1, who="p")
    run = rollout(_env(), _Reporting(distribution=[[0.5, 0.5], [1.0, 0.0], [0.0, 1.0]]), 0, steps=1, who="p")
    assert run.entropies[0] == pytest.approx(math.log(2.0) / 3.0)


def test_a_behaviour_distribution_whose_rows_do_not_sum_to_one_is_refused_past_the_tolerance() -> None:
    # Unnormalised weights over many columns once tabled an entropy above ln 5.
    tol = DISTRIBUTION_TOL
    on_the_line = 1.0 - tol  # sums to 1 - tol as floats round it: accepted
    rollout(_env(), _Reporting(distribution=[[on_the_line, 0.0], [1.0, 0.0], [0.0, 1.0]]), 0, steps=1, who="p")
    past = math.nextafter(on_the_line, 0.0)  # one float step further: refused
    for rows, worst in (([[past, 0.0], [1.0, 0.0], [0.0, 1.0]], 1.0 - past), ([[1.0] * 1000] * 3, 999.0)):
        message = f"policy 'p': behaviour_distribution() rows must sum to 1 within {tol:g}, one is off by {worst:.3g}"
        with pytest.raises(PolicyError, match=f"^{re.escape(message)}$"):
            rollout(_env(), _Reporting(distribution=rows), 0, steps=1, who="p")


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


# --- metrics: counts, radii and fractions on their boundaries ----------------------------------


def test_lattice_and_bins_accept_their_smallest_value_and_refuse_below_it() -> None:
    corners = M.arena_lattice(100.0, 2)
    np.testing.assert_array_equal(corners, [[0.0, 0.0], [0.0, 100.0], [100.0, 0.0], [100.0, 100.0]])
    with pytest.raises(ValueError, match=re.escape("lattice must be an integer >= 2, got 1")):
        M.arena_lattice(100.0, 1)
    # Two bins per axis: four agents, one per quadrant, spread perfectly.
    quadrants = [[25.0, 25.0], [25.0, 75.0], [75.0, 25.0], [75.0, 75.0]]
    assert M.spatial_entropy(quadrants, 100.0, bins=2) == pytest.approx(1.0)
    with pytest.raises(ValueError, match=re.escape("bins must be an integer >= 2, got True")):
        M.spatial_entropy(quadrants, 100.0, bins=True)


def test_coverage_counts_lattice_points_exactly_at_the_radius() -> None:
    # A 3 x 3 lattice (0, 50, 100 per axis) and one agent at the centre: the four edge
    # midpoints lie exactly 50 away, the corners 70.7.
    assert M.coverage_ratio([[50.0, 50.0]], 100.0, radius=50.0, lattice=3) == pytest.approx(5 / 9)
    assert M.coverage_ratio([[50.0, 50.0]], 100.0, radius=float(np.nextafter(50.0, 0.0)), lattice=3) == 1 / 9
    with pytest.raises(ValueError, match=re.escape("radius must be a finite number > 0, got 0.0")):
        M.coverage_ratio([[50.0, 50.0]], 100.0, radius=0.0)


def test_overlap_count_is_strict_at_its_threshold() -> None:
    threshold = 4.0 - 1e-6
    for gap, count in [(threshold, 0), (np.nextafter(threshold, 0.0), 1), (np.nextafter(threshold, 9.0), 0)]:
        assert M.overlap_count([[0.0, 0.0], [gap, 0.0]], 4.0) == count, gap
    assert M.overlap_count([[0.0, 0.0], [3.0, 0.0]], 4.0, tol=0.0) == 1
    with pytest.raises(ValueError, match=re.escape("tol must be a finite number >= 0, got -1e-09")):
        M.overlap_count([[0.0, 0.0], [3.0, 0.0]], 4.0, tol=-1e-9)


def test_steps_to_a_fraction_counts_the_step_that_reaches_it_exactly() -> None:
    trace = [10.0, 6.0, 5.0, 1.0, 0.0]  # a distance: the gain reaches exactly half at step 2
    assert M.steps_to_fraction(trace, 0.5) == 2
    assert M.steps_to_fraction(trace, 1.0) == 4  # the whole gain, only at the end
    assert M.steps_to_fraction([0.0, 4.0, 5.0, 10.0], 0.5, higher_is_better=True) == 2
    assert M.steps_to_fraction([3.0, 4.0, 3.0], 0.9) == 0  # no final gain: nothing to reach
    for bad in (0.0, float(np.nextafter(1.0, 2.0)), -0.5):
        with pytest.raises(ValueError, match=re.escape(f"fraction must be in (0, 1], got {bad!r}")):
            M.steps_to_fraction(trace, bad)


# --- stats: touching intervals, the confidence's open ends ---------------------------------------


def test_touching_intervals_are_not_separated() -> None:
    a, b = stats.Interval(2.0, 1.0, 3.0), stats.Interval(4.0, 3.0, 5.0)
    assert stats.versus(a, b) == "≈" and stats.versus(b, a) == "≈"
    c = stats.Interval(4.0, float(np.nextafter(3.0, 9.0)), 5.0)
    assert stats.versus(c, a) == "better" and stats.versus(a, c) == "worse"
    assert stats.versus(c, a, higher_is_better=False) == "worse"


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.1, 1.5])
def test_confidence_must_lie_strictly_between_zero_and_one(bad: float) -> None:
    with pytest.raises(ValueError, match=re.escape(f"confidence={bad!r} is invalid: expected a number in (0, 1)")):
        stats.iqm_interval([1.0, 2.0, 3.0], confidence=bad)


# --- flags and arenas: the smallest accepted value ----------------------------------------------


def test_positive_flags_accept_their_smallest_value_and_refuse_zero() -> None:
    from leaderboard.argtypes import nonneg_float, positive_float, positive_int

    assert positive_int("1") == 1
    with pytest.raises(ValueError, match=re.escape("expected an integer >= 1, got '0'")):
        positive_int("0")
    assert positive_float("5e-324") == 5e-324
    for bad in ("0", "0.0", "-1", "inf", "nan", "x"):
        with pytest.raises(ValueError, match=re.escape(f"expected a finite number > 0, got {bad!r}")):
            positive_float(bad)
    assert nonneg_float("0") == 0.0
    with pytest.raises(ValueError, match=re.escape("expected a number >= 0, got '-1e-300'")):
        nonneg_float("-1e-300")


def test_the_paper_arena_needs_at_least_one_agent() -> None:
    from leaderboard.evaluation.arena import paper_arena_size

    assert paper_arena_size(1) == pytest.approx(100.0 * math.sqrt(0.1))
    assert paper_arena_size(10) == 100.0
    for bad in (0, -3, True, 2.0):
        with pytest.raises(ValueError, match=re.escape(f"n_agents={bad!r} is invalid: expected an integer >= 1")):
            paper_arena_size(bad)


@pytest.mark.parametrize("scenario", ["tracking", "coverage", "multi_goal"])
@pytest.mark.parametrize("n_agents", [50, 400])
def test_the_smallest_arena_is_where_the_config_starts_refusing(scenario: str, n_agents: int) -> None:
    from leaderboard.evaluation.arena import check_fits, smallest_arena

    side = smallest_arena(scenario, n_agents)
    check_fits(scenario, n_agents, side * (1 + 1e-9), "--arena-size")  # just above: accepted
    with pytest.raises(ValueError, match=re.escape(f"--arena-size is invalid for --n {n_agents} in {scenario}")):
        check_fits(scenario, n_agents, side * (1 - 1e-6), "--arena-size")


# --- actions: the tolerance of the action box, on both paths of the check ----------------------


def _joint(value: float, dtype: Any = np.float64) -> dict[str, np.ndarray]:
    rows = {f"agent_{i}": np.array([0.5, 0.0, 0.0, 0.0, 0.0], dtype=dtype) for i in range(3)}
    rows["agent_1"] = np.array([0.0, value, 0.0, 0.0, 0.0], dtype=dtype)
    return rows


@pytest.mark.parametrize("dtype", [np.float64, object], ids=["one-conversion", "per-agent"])
def test_actions_exactly_at_the_tolerance_pass_and_one_step_beyond_fail(dtype: Any) -> None:
    from leaderboard.sandbox.factories import ACTION_TOL, check_actions

    agents = ["agent_0", "agent_1", "agent_2"]
    for ok in (1.0 + ACTION_TOL, -ACTION_TOL, 0.0, 1.0):
        assert check_actions(_joint(ok, dtype), agents, "p")[1, 1] == ok
    for bad in (np.nextafter(1.0 + ACTION_TOL, 2.0), np.nextafter(-ACTION_TOL, -1.0), 1.0 + 2 * ACTION_TOL):
        with pytest.raises(PolicyError, match=re.escape("policy 'p': action of agent_1 is ") + ".*outside the action"):
            check_actions(_joint(float(bad), dtype), agents, "p")


# --- the results store: the key fields' types --------------------------------------------------

_KEY = {"scenario": "tracking", "policy": "apf", "n_agents": 10, "seed": 0, "steps": 120}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("noise_sigma", True, "record field 'noise_sigma' must be a number, got True"),
        ("dropout_rate", "0.1", "record field 'dropout_rate' must be a number, got '0.1'"),
        ("arena_size", False, "record field 'arena_size' must be a number or null, got False"),
        ("n_agents", True, "record field 'n_agents' must be an integer, got True"),
        ("seed", 1.5, "record field 'seed' must be an integer, got 1.5"),
        ("policy", "", "record field 'policy' must be a non-empty string, got ''"),
        ("variant", 3, "record field 'variant' must be a string or null, got 3"),
    ],
)
def test_episode_keys_refuse_fields_of_the_wrong_type(field: str, value: Any, message: str) -> None:
    from leaderboard.storage.store import episode_key

    with pytest.raises(ValueError, match=re.escape(message)):
        episode_key({**_KEY, field: value})


def test_episode_keys_normalise_numbers_and_defaults() -> None:
    from leaderboard.storage.store import episode_key

    plain = episode_key(_KEY)
    assert plain == ("tracking", "apf", 10, 0, 120, 0.0, 0.0, None, None, None, None)
    assert episode_key({**_KEY, "n_agents": 10.0, "noise_sigma": 0, "starts": ""}) == plain
    with pytest.raises(ValueError, match=re.escape("record lacks the episode key fields ['steps']")):
        episode_key({k: v for k, v in _KEY.items() if k != "steps"})


# --- records: traces of exactly the right length ----------------------------------------------


def _traced(n_agents: int = 2, steps: int = 3) -> dict[str, Any]:
    record = _record(n_agents)
    record["steps"] = steps
    record["traces"] = {
        "task": [1.0] * (steps + 1),
        "clique_count": [1] * (steps + 1),
        "clique_size": [2.0] * (steps + 1),
        "policy_entropy": [0.5] * steps,
        "final_positions": [[1.0, 1.0]] * n_agents,
        "final_targets": [[5.0, 5.0]],
    }
    return record


def test_traces_must_have_exactly_their_length_and_every_agent() -> None:
    assert record_problem(_traced(), need_traces=True) is None
    long = _traced()
    long["traces"]["task"].append(1.0)
    assert record_problem(long, need_traces=True) == "trace 'task' is not 4 numbers"
    short = _traced()
    short["traces"]["policy_entropy"].pop()
    assert record_problem(short, need_traces=True) == "trace 'policy_entropy' is not 3 numbers"
    for agents in ([[1.0, 1.0]], [[1.0, 1.0]] * 3):
        missing = _traced()
        missing["traces"]["final_positions"] = agents
        assert record_problem(missing, need_traces=True) == "'final_positions' does not hold 2 agents"
    assert record_problem(long) is None  # traces are checked only where a study needs them


# --- verify: a public IQM exactly on the end of the fresh interval -----------------------------


def test_a_public_result_on_the_end_of_the_fresh_interval_is_not_flagged() -> None:
    base = {"scenario": "tracking", "policy": "apf", "coupling": None, "variant": None}
    cell = {"n_agents": 10, "steps": 120, "noise_sigma": 0.0, "dropout_rate": 0.0}
    public = [{**base, **cell, "seed": s, "final": 10.0} for s in range(3)]
    fresh = [{**base, **cell, "seed": 1000 + s, "final": 10.0} for s in range(6)]  # the range is [10, 10]
    (row,) = verify.compare(public, fresh)
    assert row["expected_low"] == row["expected_high"] == row["public_iqm"] == 10.0
    assert row["flagged"] is False and row["side"] == ""
    (moved,) = verify.compare([{**r, "final": float(np.nextafter(10.0, 0.0))} for r in public], fresh)
    assert moved["flagged"] is True and moved["side"] == "better"  # a distance: lower is better


# --- recorded starts: the horizon's two ends ---------------------------------------------------


def test_a_recorded_start_replays_one_to_its_whole_horizon_only() -> None:
    from leaderboard.evaluation.starts import load_starts

    start = load_starts("paper").get("tracking", 0)
    whole = start.reset_options(start.steps)
    assert whole["target_path"].shape[0] == start.steps + 1
    assert start.reset_options(1)["target_path"].shape[0] == 2
    for bad in (0, start.steps + 1):
        message = f"steps={bad} is invalid for recorded start "
        with pytest.raises(ValueError, match=re.escape(message) + r".*expected 1 … " + str(start.steps)):
            start.reset_options(bad)


# --- a policy process's reply: every length checked ---------------------------------------------


def test_a_packed_reply_reads_back_exactly() -> None:
    from leaderboard.sandbox.host import pack, unpack

    arrays = {"actions": np.arange(15.0).reshape(3, 5), "empty": np.zeros((0, 5))}
    header, back = unpack(pack({"op": "act"}, arrays))
    assert header == {"op": "act"}
    assert set(back) == set(arrays) and all(np.array_equal(back[k], arrays[k]) for k in arrays)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda b: b[:-8], "the arrays are shorter than their header says"),
        (lambda b: b[:-1], "the arrays are shorter than their header says"),
        (lambda b: b + b"\0", "trailing bytes after the arrays"),
        (lambda b: b + b"\0" * 8, "trailing bytes after the arrays"),
    ],
)
def test_a_reply_of_the_wrong_length_is_refused(edit: Any, message: str) -> None:
    from leaderboard.sandbox.host import pack, unpack

    with pytest.raises(ValueError, match=re.escape(message)):
        unpack(edit(pack({"op": "act"}, {"actions": np.ones((3, 5))})))


@pytest.mark.parametrize("shape", [[-1, 5], [2**31, 1], [3, "5"], [3.0, 5]])
def test_a_reply_with_an_impossible_shape_is_refused(shape: list[Any]) -> None:
    import json

    from leaderboard.sandbox.host import unpack

    head = json.dumps({"arrays": [["actions", shape]]}).encode()
    with pytest.raises(ValueError, match=re.escape(f"bad array entry {['actions', shape]!r}")):
        unpack(len(head).to_bytes(4, "little") + head + b"\0" * 120)


def test_p90_and_mad_against_numpy_on_a_skewed_distribution() -> None:
    from leaderboard.evaluation.episode_metrics import p90_and_mad

    d = np.array([0.0, 0.0, 0.0, 1.0, 10.0])  # mean 2.2, median 0: a deviation about the median would differ
    p90, mad = p90_and_mad(d)
    assert p90 == pytest.approx(np.percentile(d, 90)) == pytest.approx(6.4)
    assert mad == pytest.approx(np.mean(np.abs(d - 2.2))) == pytest.approx(3.12)
