"""The classical baselines: protocol, validation, kernels against naive references, rollouts."""

from __future__ import annotations

import math

import numpy as np
import pytest

import spin_envs
import spin_policies
from spin_policies.apf import ApfConfig, ApfGains, ApfPolicy, apf_repulsion, radial_pair_sum
from spin_policies.base import PolicyContext, view_from_array
from spin_policies.cbba import CbbaConfig, LocalCbbaPolicy, auction_assign, cbba_repulsion, sensed_neighbours
from spin_policies.lloyd import LloydConfig, gaussian_log_density, lattice_points, voronoi_centroids
from spin_policies.random_policy import RandomPolicy
from spin_policies.targets import (
    anchor_ranking,
    consensus,
    ranked_anchor_goals,
    ring_slots_multigoal,
    tracking_ring,
)

NAMES = ["apf", "cbba", "cbba_local", "lloyd", "random"]
SCENARIOS = ["tracking", "coverage", "multi_goal"]


def make_env(scenario: str, n: int = 10):
    size = 100.0 if n <= 10 else 100.0 * math.sqrt(n / 10)
    return spin_envs.make(scenario, n_agents=n, arena_size=size, reward_mode="zero")


def run(name: str, scenario: str, seed: int, steps: int, n: int = 10, **overrides):
    env = make_env(scenario, n)
    obs, _ = env.reset(seed=seed)
    policy = spin_policies.make(name, env, **overrides)
    policy.reset(seed)
    actions = []
    for _ in range(steps):
        act = policy.act(obs)
        actions.append(np.stack([act[a] for a in env.agents]))
        obs, *_ = env.step(act)
    return env, policy, np.array(actions)


# ------------------------------------------------------------------ protocol
@pytest.mark.parametrize("n", [1, 10, 100])
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("name", NAMES)
def test_actions_in_action_space(name: str, scenario: str, n: int) -> None:
    env = make_env(scenario, n)
    obs, _ = env.reset(seed=3)
    policy = spin_policies.make(name, env)
    policy.reset(3)
    for _ in range(3):
        act = policy.act(obs)
        assert set(act) == set(env.agents)
        for agent, a in act.items():
            assert a.shape == (5,) and a.dtype == np.float32
            assert env.action_space(agent).contains(a)
        p = policy.behaviour_distribution()
        assert p is not None and len(p) == n
        np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-9)
        assert (p >= 0).all()
        obs, *_ = env.step(act)


@pytest.mark.parametrize("name", NAMES)
def test_seeded_determinism(name: str) -> None:
    _, policy, first = run(name, "multi_goal", seed=5, steps=15)
    _, _, second = run(name, "multi_goal", seed=5, steps=15)
    np.testing.assert_array_equal(first, second)
    # reset() restores a fresh episode on the same policy object.
    env = make_env("multi_goal")
    obs, _ = env.reset(seed=5)
    policy.reset(5)
    np.testing.assert_array_equal(np.stack(list(policy.act(obs).values())), first[0])


def test_random_policy_uses_own_generator() -> None:
    env = make_env("tracking")
    obs, _ = env.reset(seed=0)
    policy = RandomPolicy.for_env(env)
    state = np.random.get_state()[1].copy()
    policy.reset(1)
    a = policy.act(obs)
    policy.reset(2)
    b = policy.act(obs)
    np.testing.assert_array_equal(np.random.get_state()[1], state)
    assert not np.array_equal(a["agent_0"], b["agent_0"])


@pytest.mark.parametrize("name", NAMES)
def test_foreign_observations_raise(name: str) -> None:
    policy = spin_policies.make(name, make_env("tracking"))
    other_scenario, _ = make_env("coverage").reset(seed=0)
    with pytest.raises(ValueError, match="tracking"):
        policy.act(other_scenario)
    other_n, _ = spin_envs.make("tracking", n_agents=12).reset(seed=0)
    with pytest.raises(ValueError, match="missing|unknown"):
        policy.act(other_n)
    with pytest.raises(ValueError, match="N=10"):
        policy.act_array(np.zeros((12, 30), np.float32))


@pytest.mark.parametrize("name", [*NAMES, "spin", "mappo"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_observations_are_refused(name: str, bad: float) -> None:
    env = make_env("coverage")
    obs, _ = env.reset(seed=0)
    policy = spin_policies.make(name, env)
    obs["agent_6"] = obs["agent_6"].copy()
    obs["agent_6"][5] = bad
    with pytest.raises(ValueError, match=r"observation of agent_6 has (nan|inf|-inf) at entry 5: expected finite"):
        policy.act(obs)


@pytest.mark.parametrize("name", NAMES)
def test_missing_agents_are_named(name: str) -> None:
    env = make_env("coverage")
    obs, _ = env.reset(seed=0)
    policy = spin_policies.make(name, env)
    del obs["agent_3"], obs["agent_7"]
    with pytest.raises(ValueError, match=r"missing \['agent_3', 'agent_7'\]"):
        policy.act(obs)


@pytest.mark.parametrize("name", NAMES)
def test_make_and_unknown_override(name: str) -> None:
    env = make_env("tracking")
    assert isinstance(spin_policies.make(name, env), spin_policies.policy_class(name))
    with pytest.raises(TypeError, match="unknown option"):
        spin_policies.make(name, env, not_a_field=1)


def test_make_with_gymnasium_view_and_overrides() -> None:
    import gymnasium

    env = gymnasium.make("spin/Coverage-v0")
    policy = spin_policies.make("apf", env, boundary_margin=10.0)
    assert isinstance(policy, ApfPolicy) and policy.config.boundary_margin == 10.0
    assert spin_policies.ApfPolicy is ApfPolicy and spin_policies.LocalCbbaPolicy is LocalCbbaPolicy


@pytest.mark.parametrize(
    "build",
    [
        lambda: ApfConfig(ring_radius=-1.0),
        lambda: ApfConfig(boundary_margin=0.0),
        lambda: ApfGains(0.9, 10.0, 0.5, 1.0),
        lambda: CbbaConfig(consensus_rounds=0),
        lambda: CbbaConfig(bid_pin=1.0),
        lambda: LloydConfig(lattice=1),
        lambda: LloydConfig(action_map="fast"),
    ],
)
def test_config_validation_names_the_field(build) -> None:
    with pytest.raises(ValueError, match=r"\w+=.* is invalid: expected"):
        build()


# ------------------------------------------------------------------- kernels
def loop_pair_sum(x: np.ndarray, weight, radius: float | None) -> np.ndarray:
    out = np.zeros_like(x)
    for i in range(len(x)):
        for j in range(len(x)):
            d = math.dist(x[i], x[j])
            if i != j and (radius is None or d <= radius):
                out[i] += (x[i] - x[j]) * weight(d)
    return out


@pytest.mark.parametrize("n", [7, 150])
def test_apf_repulsion_matches_double_loop(n: int) -> None:
    rng = np.random.default_rng(n)
    x = rng.uniform(0, 40 if n < 20 else 120, size=(n, 2))
    x[1] = x[0] + 0.3  # a pair closer than 1 exercises max(d, 1)
    expected = loop_pair_sum(x, lambda d: max(d, 1.0) ** -3, 15.0)
    np.testing.assert_allclose(apf_repulsion(x, 15.0), expected, rtol=1e-12, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("n", [9, 140])
def test_cbba_repulsion_matches_double_loop(n: int) -> None:
    x = np.random.default_rng(n).uniform(0, 100, size=(n, 2))
    expected = loop_pair_sum(x, lambda d: max(d, 1.0) ** -2, None)
    np.testing.assert_allclose(cbba_repulsion(x), expected, rtol=1e-10, atol=1e-12)
    dense = radial_pair_sum(x, lambda d: np.maximum(d, 1.0) ** -2, dense_max=10**6)
    np.testing.assert_allclose(cbba_repulsion(x), dense, rtol=1e-10, atol=1e-12)


def loop_auction(benefit: np.ndarray) -> np.ndarray:
    n, s = benefit.shape
    slot_of = [-1] * n
    free = [True] * s
    while any(a < 0 for a in slot_of) and any(free):
        proposals: dict[int, list[int]] = {}
        for i in range(n):
            if slot_of[i] < 0:
                best = max((j for j in range(s) if free[j]), key=lambda j: (benefit[i, j], -j))
                proposals.setdefault(best, []).append(i)
        for j, bidders in proposals.items():
            winner = max(bidders, key=lambda i: (benefit[i, j], -i))
            slot_of[winner], free[j] = j, False
    for i in range(n):
        if slot_of[i] < 0:
            slot_of[i] = max(range(s), key=lambda j: (benefit[i, j], -j))
    return np.array(slot_of)


@pytest.mark.parametrize("shape", [(10, 10), (10, 9), (10, 18), (7, 3), (1, 4), (25, 25)])
def test_auction_matches_loop_reference(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    for trial in range(20):
        benefit = -rng.uniform(0, 50, size=shape)
        if trial % 2:
            benefit = np.round(benefit / 10)  # many ties, in agents and slots
        np.testing.assert_array_equal(auction_assign(benefit), loop_auction(benefit))


def brute_centroids(x: np.ndarray, points: np.ndarray, density: np.ndarray) -> np.ndarray:
    sums = np.zeros_like(x)
    mass = np.zeros(len(x))
    for q, w in zip(points, density, strict=True):
        i = min(range(len(x)), key=lambda k: (math.dist(q, x[k]), k))
        sums[i] += w * q
        mass[i] += w
    return np.where(mass[:, None] > 0, sums / np.where(mass > 0, mass, 1)[:, None], x)


def test_lloyd_centroids_match_brute_force() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 100, size=(8, 2))
    points = lattice_points(100.0, 24)
    np.testing.assert_allclose(
        voronoi_centroids(x, points), brute_centroids(x, points, np.ones(len(points))), atol=1e-9
    )
    targets = np.array([[30.0, 40.0], [70.0, 70.0]])
    log_density = gaussian_log_density(points, targets, 12.0)
    expected = brute_centroids(x, points, np.exp(log_density))
    np.testing.assert_allclose(voronoi_centroids(x, points, log_density), expected, atol=1e-6)
    # Far from the density the per-cell normalisation still gives a centroid inside the cell.
    far = gaussian_log_density(points, np.array([[2.0, 2.0]]), 1.0)
    c = voronoi_centroids(x, points, far)
    assert np.isfinite(c).all() and (c >= 0).all() and (c <= 100).all()


def test_lloyd_coverage_reduces_coverage_cost() -> None:
    env, _, _ = run("lloyd", "coverage", seed=2, steps=60)
    points = lattice_points(100.0, 32)

    def cost(x: np.ndarray) -> float:
        return float((((points[:, None] - x[None]) ** 2).sum(-1).min(1)).mean())

    start = make_env("coverage")
    start.reset(seed=2)
    assert cost(env.unwrapped.positions) < 0.6 * cost(start.unwrapped.positions)


# ------------------------------------------------------------------- targets
def test_anchor_ranking_and_ties() -> None:
    anchors = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [50.0, 0.0]])
    x = np.array([[10.0, 0.0]])  # anchors 0 and 2 tie at gap 10
    assert anchor_ranking(x, anchors).tolist() == [3, 0, 2, 1]
    goals = ranked_anchor_goals(np.zeros((6, 2)) + [10.0, 0.0], anchors)
    np.testing.assert_array_equal(goals, anchors[[3, 0, 2, 1, 3, 0]])


@pytest.mark.slow
def test_ring_slots_multigoal_matches_loop() -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 100, size=(13, 2))
    goals = np.array([[20.0, 20.0], [80.0, 20.0], [50.0, 80.0]])
    nearest = [int(np.argmin([math.dist(p, g) for g in goals])) for p in x]
    expected = []
    for i, g in enumerate(nearest):
        group = [k for k in range(len(x)) if nearest[k] == g]
        r, n_g = group.index(i), len(group)
        expected.append(goals[g] + 6.5 * np.array([math.cos(2 * math.pi * r / n_g), math.sin(2 * math.pi * r / n_g)]))
    np.testing.assert_allclose(ring_slots_multigoal(x, goals, 6.5), expected, atol=1e-12)


def test_per_agent_estimates() -> None:
    rng = np.random.default_rng(2)
    x = rng.uniform(0, 100, size=(9, 2))
    goals = np.array([[20.0, 20.0], [80.0, 20.0], [50.0, 80.0]])
    estimates = np.repeat(goals[None], 9, axis=0)
    np.testing.assert_allclose(ring_slots_multigoal(x, estimates, 6.5), ring_slots_multigoal(x, goals, 6.5))
    # One agent's bad estimate moves only its own goal; the consensus ignores it.
    estimates[4] += 30.0
    np.testing.assert_allclose(consensus(estimates), goals)
    moved = ring_slots_multigoal(x, estimates, 6.5) - ring_slots_multigoal(x, goals, 6.5)
    assert np.allclose(np.delete(moved, 4, axis=0), 0) and np.allclose(moved[4], 30.0)
    np.testing.assert_allclose(tracking_ring(np.full((4, 2), 5.0), 4, 2.0)[1], [5.0, 7.0], atol=1e-12)
    with pytest.raises(ValueError, match="goals has shape"):
        ring_slots_multigoal(x, np.zeros((8, 3, 2)), 6.5)


# --------------------------------------------------------------------- CBBA
def test_cbba_bid_distribution_shape() -> None:
    env, policy, _ = run("cbba", "coverage", seed=0, steps=2)
    bids = policy.behaviour_distribution()
    assert bids.shape == (10, 9 * 2 + 1)
    np.testing.assert_allclose(bids[:, -1], 0.04)
    assert policy.control_distribution().shape == (10, 5)
    np.testing.assert_allclose(policy.control_distribution()[:, 4], 0.06)


def test_local_cbba_connected_swarm_is_conflict_free() -> None:
    # Every agent senses every other: after one step of consensus rounds no two agents share a slot.
    env = spin_envs.make("tracking", n_agents=6, reward_mode="zero")
    positions = np.array([[50.0, 50.0], [55.0, 50.0], [50.0, 55.0], [45.0, 50.0], [50.0, 45.0], [54.0, 54.0]])
    obs, _ = env.reset(seed=0, options={"positions": positions, "targets": [[60.0, 60.0]]})
    policy = LocalCbbaPolicy.for_env(env, consensus_rounds=6)
    policy.act(obs)
    assert len(set(policy.assignment.tolist())) == 6


def test_sensed_neighbours_identify_the_env_peers() -> None:
    env = make_env("coverage", 40)
    obs, _ = env.reset(seed=4)
    base = env.unwrapped
    ctx = PolicyContext.from_env(env)
    view = view_from_array(np.stack([obs[a] for a in base.possible_agents]).astype(np.float64), ctx)
    idx, mask = sensed_neighbours(view)
    ref_idx, ref_mask = spin_envs.core.nearest_peers(base.positions, base.config.sense_radius, base.config.k_max)
    np.testing.assert_array_equal(mask, ref_mask)
    np.testing.assert_array_equal(idx[mask], ref_idx[ref_mask])


def test_local_cbba_resolves_conflicts_through_links() -> None:
    ctx = PolicyContext("tracking", 2, 1, 8, 100.0, 15.0, ("agent_0", "agent_1"))
    cfg = spin_envs.TrackingConfig(n_agents=2)
    target = np.array([[50.0, 50.0]])  # slots (59, 50) and (41, 50)
    far = np.array([[75.0, 49.0], [75.0, 80.0]])  # both prefer slot 0; 31 apart: no link
    near = np.array([[70.0, 49.0], [70.0, 56.0]])  # both prefer slot 0; 7 apart: linked
    local = LocalCbbaPolicy(ctx)
    local.act_array(spin_envs.build_observations(far, np.zeros((2, 2)), target, cfg))
    assert local.assignment.tolist() == [0, 0]  # nobody told them
    local.act_array(spin_envs.build_observations(near, np.zeros((2, 2)), target, cfg))
    assert local.assignment.tolist() == [0, 1]  # agent 0 bids higher and keeps slot 0


# ------------------------------------------------------------------ rollouts
def test_apf_reaches_tracking_target() -> None:
    env, _, _ = run("apf", "tracking", seed=0, steps=120)
    assert env.unwrapped.task_metric() < 8.0


@pytest.mark.parametrize("name", ["cbba", "cbba_local", "lloyd"])
def test_controllers_improve_multigoal(name: str) -> None:
    start = make_env("multi_goal")
    start.reset(seed=1)
    env, _, _ = run(name, "multi_goal", seed=1, steps=120)
    assert env.unwrapped.task_metric() < 0.5 * start.unwrapped.task_metric()
