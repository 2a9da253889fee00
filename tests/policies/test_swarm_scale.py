"""The baselines' swarm-scale code paths against their dense versions, at small N.

CBBA's auctions on a KD-tree and sparse lists must give the dense auctions' assignments
exactly (ties included); Lloyd's compiled lattice owners the KD-tree's owners and centroids
bit for bit; the compiled repulsion and bid entropy the dense sums to 1e-12.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

import spin_envs
import spin_policies
from leaderboard.evaluation import metrics as M
from spin_policies.apf import radial_pair_sum
from spin_policies.auction import sparse_auction_assign
from spin_policies.base import PolicyContext
from spin_policies.cbba import CbbaConfig, CbbaPolicy, LocalCbbaPolicy, auction_assign, cbba_repulsion, slot_distances
from spin_policies.lloyd import gaussian_log_density, lattice_axis, lattice_log_density, lattice_points
from spin_policies.swarm_kernels import bid_entropy, inverse_square_sum, lattice_owners

SCENARIOS = ("tracking", "coverage", "multi_goal")
TARGET = np.array([[50.0, 50.0]])  # Tracking's slot 0 is at (59, 50), as in test_ties.py


def context(n: int) -> PolicyContext:
    return PolicyContext("tracking", n, 1, 8, 100.0, 15.0, tuple(f"agent_{i}" for i in range(n)))


def assignment(policy: CbbaPolicy, positions: list[list[float]]) -> list[int]:
    pos = np.array(positions, dtype=np.float64)
    cfg = spin_envs.TrackingConfig(n_agents=len(pos))
    policy.act_array(spin_envs.build_observations(pos, np.zeros_like(pos), TARGET, cfg))
    assert policy.assignment is not None
    return policy.assignment.tolist()


def paper_arena(n: int) -> float:
    return 100.0 * math.sqrt(max(n, 10) / 10)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cbba", "cbba_local"])
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("n", [7, 60])
def test_sparse_auctions_equal_the_dense_ones_step_by_step(name: str, scenario: str, n: int) -> None:
    env = spin_envs.make(scenario, n_agents=n, max_cycles=12, noise_sigma=0.5 if n == 7 else 0.0)
    dense = spin_policies.make(name, env, dense_max=10**6)
    sparse = spin_policies.make(name, env, dense_max=0)
    obs, _ = env.reset(seed=n)
    dense.reset(3)
    sparse.reset(3)
    for _ in range(12):
        a, b = dense.act(obs), sparse.act(obs)
        np.testing.assert_array_equal(sparse.assignment, dense.assignment)
        assert all(np.array_equal(a[k], b[k]) for k in a)
        bids = dense.behaviour_distribution()
        assert bids is not None
        np.testing.assert_allclose(sparse.behaviour_entropy(), M.per_agent_policy_entropy(bids), rtol=0, atol=1e-12)
        obs, *_ = env.step(a)


@pytest.mark.parametrize("cls", [CbbaPolicy, LocalCbbaPolicy], ids=["auction", "local"])
def test_sparse_auctions_break_exact_ties_like_the_dense_ones(cls: type[CbbaPolicy]) -> None:
    def sparse(n: int) -> CbbaPolicy:
        return cls(context(n), CbbaConfig(dense_max=0))

    for offset in (3.0, 7.0):
        above, below = [59.0, 50.0 + offset], [59.0, 50.0 - offset]
        assert assignment(sparse(2), [above, below]) == [0, 1]
        assert assignment(sparse(2), [below, above]) == [0, 1]
    relay = [[59.0, 58.0], [70.0, 50.0], [59.0, 42.0]]
    assert assignment(sparse(3), relay) == assignment(cls(context(3)), relay)
    if cls is LocalCbbaPolicy:
        policy = sparse(2)
        assert assignment(policy, [[59.0, 58.0], [59.0, 42.0]]) == [0, 0]
        assert assignment(policy, [[59.0, 53.0], [59.0, 47.0]]) == [0, 1]


@pytest.mark.parametrize("shape", [(30, 30), (30, 45), (40, 12), (1, 5), (200, 201)])
def test_sparse_auction_assign_matches_the_dense_auction(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(shape[0] * 1000 + shape[1])
    x = rng.uniform(0, 100, (shape[0], 2))
    slots = rng.uniform(40, 60, (shape[1], 2))
    slots[1] = slots[0] + [0.0, 1e-13]  # a near-tie the tree's distances cannot tell apart
    np.testing.assert_array_equal(sparse_auction_assign(x, slots), auction_assign(-slot_distances(x, slots)))


def test_bid_entropy_leaves_out_only_negligible_rings() -> None:
    rng = np.random.default_rng(1)
    centres = np.array([[10.0, 10.0], [500.0, 480.0], [14.0, 30.0]])  # one ring far from every agent
    count, radius = 7, 2.5
    offsets = radius * np.stack(
        [np.cos(2 * np.pi * np.arange(count) / count), np.sin(2 * np.pi * np.arange(count) / count)], 1
    )
    slots = np.repeat(centres, count, axis=0) + np.tile(offsets, (3, 1))
    x = rng.uniform(0, 40, (25, 2))
    for pin in (0.0, 0.04):
        p = np.exp(-slot_distances(x, slots))
        p = np.concatenate([(1 - pin) * p / p.sum(1, keepdims=True), np.full((len(x), 1), pin)], axis=1)
        got = bid_entropy(x, slots, centres, count, radius, pin)
        np.testing.assert_allclose(got, M.per_agent_policy_entropy(p), rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [2, 129, 400])
def test_compiled_repulsion_matches_the_dense_sum(n: int) -> None:
    x = np.random.default_rng(n).uniform(0, 200, (n, 2))
    x[1] = x[0] + 0.3  # a pair closer than 1: max(d, 1)
    dense = radial_pair_sum(x, lambda d: np.maximum(d, 1.0) ** -2, dense_max=10**6)
    scale = np.abs(dense).max()
    np.testing.assert_allclose(inverse_square_sum(x[:, 0].copy(), x[:, 1].copy()), dense, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(cbba_repulsion(x), dense, rtol=0, atol=1e-12 * scale)


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["uniform", "clustered", "outside", "one", "coincident"])
def test_lattice_owners_equal_the_kd_tree(layout: str) -> None:
    rng = np.random.default_rng(7)
    side, arena = 90, 250.0
    x = {
        "uniform": rng.uniform(0, arena, (300, 2)),
        "clustered": arena / 2 + rng.normal(0, 8, (200, 2)),
        "outside": rng.uniform(-30, arena + 30, (50, 2)),  # noisy broadcasts may leave the arena
        "one": np.array([[3.0, 240.0]]),
        "coincident": np.repeat(rng.uniform(0, arena, (20, 2)), 2, axis=0) + [[0.0, 0.0], [1e-9, 0.0]] * 20,
    }[layout]
    _, expected = cKDTree(x).query(lattice_points(arena, side), k=1)
    owners = lattice_owners(np.ascontiguousarray(x[:, 0]), np.ascontiguousarray(x[:, 1]), lattice_axis(arena, side), 8)
    np.testing.assert_array_equal(owners, expected)


@pytest.mark.parametrize("m", [1, 3, 9])
def test_lattice_log_density_is_gaussian_log_density_bit_for_bit(m: int) -> None:
    centres = np.random.default_rng(m).uniform(0, 316.0, (m, 2))
    axis = lattice_axis(316.0, 120)
    np.testing.assert_array_equal(
        lattice_log_density(axis, centres, 6.0), gaussian_log_density(lattice_points(316.0, 120), centres, 6.0)
    )


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_lloyd_block_search_gives_the_same_actions(scenario: str) -> None:
    n = 60
    env = spin_envs.make(scenario, n_agents=n, arena_size=paper_arena(n), max_cycles=8)
    kd = spin_policies.make("lloyd", env, bucket_min=10**6)
    blocks = spin_policies.make("lloyd", env, bucket_min=1)
    obs, _ = env.reset(seed=2)
    for _ in range(8):
        a, b = kd.act(obs), blocks.act(obs)
        assert all(np.array_equal(a[k], b[k]) for k in a)
        obs, *_ = env.step(a)


def test_swarm_scale_options_are_validated() -> None:
    with pytest.raises(ValueError, match=r"CbbaConfig.dense_max=-1 is invalid"):
        CbbaConfig(dense_max=-1)
    with pytest.raises(ValueError, match=r"LloydConfig.bucket_min=0 is invalid"):
        spin_policies.lloyd.LloydConfig(bucket_min=0)
