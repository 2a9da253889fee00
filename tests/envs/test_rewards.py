"""Each scenario's shaped reward and metric against its documented formula, computed here from scratch.

* Tracking: ``−D / (10·s)``, ``D`` the mean agent–target distance after the step.
* MultiGoal: ``−(D + 5·imbalance) / (10·s)``, ``D`` the mean nearest-goal distance, ``imbalance``
  the mean absolute deviation of the goal head-counts from ``N/M`` divided by ``N/M`` (an agent
  equidistant from two goals counts for the lower index).
* Coverage: ``−√H / (10·s)``, ``H`` the mean squared distance from the ``P × P`` lattice of
  ``linspace(0, L, P)`` per axis to the nearest agent; the metric is the normalised entropy of
  the 10 × 10 occupancy histogram.

``s = L / 100``. The states are set through ``reset(options=...)`` and a zero action holds every
agent in place, so the reward of the first step is the formula at the given positions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import spin_envs
from spin_envs.scenarios.multigoal import goal_counts


def _hold_step(env_id: str, positions: np.ndarray, arena: float, **options: np.ndarray) -> tuple[float, object]:
    """Reset at ``positions`` (and options), take one zero-action step; return ``(reward, env)``."""
    env = spin_envs.make(env_id, n_agents=len(positions), arena_size=arena).unwrapped
    env.reset(seed=0, options={"positions": positions, **options})
    _, reward, _ = env.step_arrays(np.zeros((len(positions), 5)))
    np.testing.assert_array_equal(env.positions, positions)  # nobody moved
    return reward, env


def _mean_nearest(positions: np.ndarray, points: np.ndarray) -> float:
    d = np.sqrt(((positions[:, None, :] - points[None, :, :]) ** 2).sum(-1))
    return float(d.min(axis=1).mean())


def _multigoal_reference(positions: np.ndarray, goals: np.ndarray, arena: float) -> float:
    n, m = len(positions), len(goals)
    counts = [0] * m
    for x in positions:
        dists = [math.dist(x, g) for g in goals]
        counts[dists.index(min(dists))] += 1  # first minimum: ties to the lower goal index
    fair = n / m
    imbalance = sum(abs(c - fair) for c in counts) / m / fair
    return -(_mean_nearest(positions, goals) + 5.0 * imbalance) / (10.0 * arena / 100.0)


@pytest.mark.parametrize("arena", [100.0, 200.0])
def test_multigoal_reward_is_its_formula_with_unbalanced_goals(arena: float) -> None:
    """Head-counts (6, 3, 1): imbalance 0.53, so the weight 5 moves the reward by ~2.7/(10·s)."""
    s = arena / 100.0
    goals = s * np.array([[20.0, 20.0], [80.0, 20.0], [50.0, 80.0]])
    near0 = [[14.0, 14.0], [20.0, 14.0], [26.0, 14.0], [14.0, 26.0], [20.0, 26.0], [26.0, 26.0]]
    near1 = [[74.0, 20.0], [86.0, 20.0], [80.0, 26.0]]
    near2 = [[50.0, 86.0]]
    positions = s * np.array(near0 + near1 + near2)
    reward, _ = _hold_step("multi_goal", positions, arena, targets=goals)
    expected = _multigoal_reference(positions, goals, arena)
    assert reward == pytest.approx(expected, rel=1e-12)
    # the imbalance term is there and weighs 5 per unit
    d_only = -_mean_nearest(positions, goals) / (10.0 * s)
    imbalance = (8.0 / 3.0 + 1.0 / 3.0 + 7.0 / 3.0) / 3.0 / (10.0 / 3.0)
    assert (d_only - reward) * 10.0 * s == pytest.approx(5.0 * imbalance, rel=1e-12)


def test_multigoal_reward_with_balanced_goals_is_the_distance_term() -> None:
    """Head-counts (2, 2, 2) with N = 6: imbalance 0, the reward is ``−D / 10``."""
    goals = np.array([[20.0, 20.0], [80.0, 20.0], [50.0, 80.0]])
    positions = np.array([[14.0, 20.0], [26.0, 20.0], [74.0, 20.0], [86.0, 20.0], [50.0, 74.0], [50.0, 86.0]])
    reward, _ = _hold_step("multi_goal", positions, 100.0, targets=goals)
    assert reward == pytest.approx(-6.0 / 10.0, rel=1e-12)


def test_multigoal_an_equidistant_agent_counts_for_the_lower_goal() -> None:
    """Agent 5 is exactly 30 from goals 0 and 1: it joins goal 0, making the counts (3, 1, 2)
    (imbalance 1/3) rather than the balanced (2, 2, 2)."""
    goals = np.array([[20.0, 20.0], [80.0, 20.0], [50.0, 80.0]])
    positions = np.array([[14.0, 20.0], [26.0, 20.0], [86.0, 20.0], [50.0, 74.0], [50.0, 86.0], [50.0, 20.0]])
    reward, _ = _hold_step("multi_goal", positions, 100.0, targets=goals)
    assert reward == pytest.approx(_multigoal_reference(positions, goals, 100.0), rel=1e-12)
    mean_distance = (5 * 6.0 + 30.0) / 6
    assert reward == pytest.approx(-(mean_distance + 5.0 / 3.0) / 10.0, rel=1e-12)
    np.testing.assert_array_equal(goal_counts(positions[None], goals[None]), [[3, 1, 2]])


@pytest.mark.parametrize("arena", [100.0, 200.0])
def test_tracking_reward_is_minus_the_mean_distance_over_ten_s(arena: float) -> None:
    """A recorded path puts the target at a known point after the step; distances 3–4–5 triangles."""
    s = arena / 100.0
    path = np.full((121, 1, 2), 50.0 * s)
    path[1] = [[40.0 * s, 40.0 * s]]
    positions = s * np.array([[43.0, 44.0], [37.0, 36.0], [40.0, 50.0], [70.0, 40.0]])
    reward, env = _hold_step("tracking", positions, arena, target_path=path)
    np.testing.assert_array_equal(env.targets, path[1])
    mean = (5.0 + 5.0 + 10.0 + 30.0) / 4.0 * s
    assert reward == pytest.approx(-mean / (10.0 * s), rel=1e-12)
    assert env.task_metric() == pytest.approx(mean, rel=1e-12)


def _lloyd_cost(positions: np.ndarray, arena: float, lattice: int) -> float:
    axis = np.linspace(0.0, arena, lattice)
    points = np.array([[x, y] for x in axis for y in axis])
    d2 = ((points[:, None, :] - positions[None, :, :]) ** 2).sum(-1)
    return float(d2.min(axis=1).mean())


@pytest.mark.parametrize(("arena", "lattice"), [(100.0, 16), (200.0, 5), (100.0, 2)])
def test_coverage_reward_is_minus_root_lloyd_cost_over_ten_s(arena: float, lattice: int) -> None:
    """On a sampled start held in place, at two arena sizes and three lattice sizes."""
    env = spin_envs.make("coverage", n_agents=8, arena_size=arena, lloyd_lattice=lattice).unwrapped
    env.reset(seed=lattice)
    start = env.positions
    _, reward, _ = env.step_arrays(np.zeros((8, 5)))
    np.testing.assert_array_equal(env.positions, start)
    expected = -math.sqrt(_lloyd_cost(env.positions, arena, lattice)) / (10.0 * arena / 100.0)
    assert reward == pytest.approx(expected, rel=1e-12)


def test_coverage_reward_of_a_single_agent_at_a_corner() -> None:
    """Lattice 2 is the four corners; one agent on (0, 0): ``H = (0 + L² + L² + 2L²) / 4``."""
    env = spin_envs.make("coverage", n_agents=1, lloyd_lattice=2).unwrapped
    env.reset(seed=0, options={"positions": [[0.0, 0.0]]})
    _, reward, _ = env.step_arrays(np.zeros((1, 5)))
    assert reward == pytest.approx(-math.sqrt(1e4) / 10.0, rel=1e-12)


def _entropy_reference(positions: np.ndarray, arena: float) -> float:
    counts: dict[tuple[int, int], int] = {}
    for x, y in positions:
        cell = (min(int(x * 10 // arena), 9), min(int(y * 10 // arena), 9))
        counts[cell] = counts.get(cell, 0) + 1
    n = len(positions)
    h = -sum(c / n * math.log(c / n) for c in counts.values())
    return h / math.log(100)


def test_coverage_metric_is_the_normalised_occupancy_entropy_with_cell_edges() -> None:
    """Agents exactly on cell edges go to the upper cell; on the far wall, to the last cell."""
    positions = np.array(
        [[0.0, 0.0], [10.0, 0.0], [100.0, 100.0], [95.0, 100.0], [50.0, 50.0], [49.0, 50.0], [20.0, 70.0], [20.0, 75.0]]
    )
    env = spin_envs.make("coverage", n_agents=len(positions), body_radius=0.0).unwrapped
    env.reset(seed=0, options={"positions": positions})
    got = env.task_metric()
    assert got == pytest.approx(_entropy_reference(positions, 100.0), rel=1e-12)
    # (0,0) and (10,0) in different cells; (100,100), (95,100) share the last cell; (50,50) and (49,50) differ
    assert got == pytest.approx((-(4 * (1 / 8) * math.log(1 / 8)) - 2 * (2 / 8) * math.log(2 / 8)) / math.log(100))


@pytest.mark.parametrize("env_id", ["tracking", "multi_goal"])
def test_default_agent_credit_averages_to_the_team_reward(env_id: str) -> None:
    """``R + (D − d_i)/(10·s)``: closer agents are credited more, and the mean over agents is ``R``."""
    scenario = spin_envs.get_scenario(env_id)
    cfg = spin_envs.default_config(env_id)
    rng = np.random.default_rng(4)
    positions = rng.uniform(0, 100, size=(2, 10, 2))
    targets = rng.uniform(0, 100, size=(2, scenario.n_targets(cfg), 2))
    team = scenario.reward(positions, targets, cfg)
    credit = scenario.agent_credit(positions, targets, team, cfg)
    d = np.sqrt(((positions[:, :, None] - targets[:, None]) ** 2).sum(-1)).min(-1)
    np.testing.assert_allclose(credit, team[:, None] + (d.mean(1, keepdims=True) - d) / 10.0, rtol=1e-12)
    np.testing.assert_allclose(credit.mean(1), team, rtol=1e-12)
