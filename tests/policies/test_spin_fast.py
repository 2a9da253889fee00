"""SPIN's exact fast paths against the full pipeline and against plain references.

``contraction="auto"`` (the default) skips the clique MPS and the reconciliation for the
product state; ``contraction="full"`` runs them. Both must give the same actions,
amplitudes and behaviour distributions to 1e-12, on the prototype's recorded states and on
random ones. The per-step helpers that replaced slower code (the dense mutual graph, the
median over agents, the compiled anchor ranking, the cached ring) are checked against the code they replaced.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import spin_envs
from spin_policies import tensor
from spin_policies.base import PolicyContext
from spin_policies.spin import SpinConfig, SpinPolicy, density_coherence, product_coherence
from spin_policies.targets import _median_over_agents, anchor_ranking, consensus, ranked_anchor_goals, tracking_ring
from spin_policies.topology import build_topology, knn_within, maximal_cliques, mutual_degrees, mutual_knn_edges

GOLDEN = np.load(Path(__file__).parents[1] / "data" / "golden_prototype_n10.npz")
CONFIGS = {
    "tracking": spin_envs.TrackingConfig,
    "coverage": spin_envs.CoverageConfig,
    "multi_goal": spin_envs.MultiGoalConfig,
}
N_TARGETS = {"tracking": 1, "coverage": 9, "multi_goal": 3}
EXACT = 1e-12


def context(scenario: str, n: int, arena: float = 100.0) -> PolicyContext:
    return PolicyContext(scenario, n, N_TARGETS[scenario], 8, arena, 15.0, tuple(f"agent_{i}" for i in range(n)))


def pair(scenario: str, n: int, arena: float = 100.0) -> tuple[SpinPolicy, SpinPolicy]:
    """The default policy and the same policy with the full contraction."""
    ctx = context(scenario, n, arena)
    return SpinPolicy(ctx, SpinConfig()), SpinPolicy(ctx, SpinConfig(contraction="full"))


def assert_same_step(fast: SpinPolicy, full: SpinPolicy, obs: np.ndarray) -> np.ndarray:
    """One step of both; returns the fast policy's actions."""
    actions = fast.act_array(obs)
    np.testing.assert_allclose(actions, full.act_array(obs), rtol=0, atol=EXACT)
    np.testing.assert_allclose(fast.amplitudes, full.amplitudes, rtol=0, atol=EXACT)
    np.testing.assert_allclose(fast.behaviour_distribution(), full.behaviour_distribution(), rtol=0, atol=EXACT)
    return actions


def test_contraction_is_validated() -> None:
    assert SpinConfig().contraction == "auto"
    with pytest.raises(ValueError, match=r"contraction='dense' is invalid: expected 'auto' or 'full'"):
        SpinConfig(contraction="dense")  # type: ignore[arg-type]


@pytest.mark.slow
@pytest.mark.parametrize("scenario", list(CONFIGS))
@pytest.mark.parametrize("trial", range(3))
def test_auto_equals_full_on_the_recorded_states(scenario: str, trial: int) -> None:
    key = f"{scenario}_spin_trial{trial}"
    pos, vel, tgt = (GOLDEN[f"{key}_{part}"] for part in ("positions", "velocities", "targets"))
    fast, full = pair(scenario, pos.shape[1])
    cfg = CONFIGS[scenario]()
    for t in range(60):  # half of each episode keeps the suite fast; the amplitudes carry over
        assert_same_step(fast, full, spin_envs.build_observations(pos[t], vel[t], tgt[t], cfg))


@settings(max_examples=25, deadline=None)
@given(
    scenario=st.sampled_from(list(CONFIGS)),
    n=st.integers(1, 40),
    spread=st.floats(8.0, 100.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_auto_equals_full_on_random_states(scenario: str, n: int, spread: float, seed: int) -> None:
    """Random crowds (tight spreads make large cliques) and random complex amplitudes."""
    rng = np.random.default_rng(seed)
    m = N_TARGETS[scenario]
    fast, full = pair(scenario, n)
    amplitudes = rng.normal(size=(n, 5)) + 1j * rng.normal(size=(n, 5))
    amplitudes /= np.linalg.norm(amplitudes, axis=1, keepdims=True)
    fast._amplitudes, full._amplitudes = amplitudes.copy(), amplitudes.copy()
    cfg = CONFIGS[scenario](n_agents=n)
    for _ in range(3):
        x = 50.0 + rng.uniform(-spread / 2, spread / 2, size=(n, 2))
        targets = rng.uniform(10.0, 90.0, size=(m, 2))
        obs = spin_envs.build_observations(x, rng.normal(size=(n, 2)), targets, cfg)
        assert_same_step(fast, full, obs)


@pytest.mark.parametrize("scenario", list(CONFIGS))
def test_auto_equals_full_along_an_episode(scenario: str) -> None:
    """Closed loop on the default env: the fast policy drives, the full one sees the same observations."""
    env = spin_envs.make(scenario, n_agents=25, reward_mode="zero")
    fast, full = pair(scenario, 25, env.unwrapped.config.arena_size)
    obs, _ = env.reset(seed=3)
    for _ in range(40):
        actions = assert_same_step(fast, full, np.stack([obs[a] for a in fast.context.agents]))
        obs, *_ = env.step(dict(zip(fast.context.agents, actions.astype(np.float32), strict=True)))


@pytest.mark.parametrize("scenario", ["tracking", "coverage"])
def test_the_fast_path_builds_the_topology_only_when_asked(scenario: str) -> None:
    policy = SpinPolicy(context(scenario, 30))
    assert policy.last_topology() is None
    rng = np.random.default_rng(0)
    x = rng.uniform(35.0, 65.0, size=(30, 2))
    targets = rng.uniform(10.0, 90.0, size=(N_TARGETS[scenario], 2))
    policy.act_array(spin_envs.build_observations(x, np.zeros((30, 2)), targets, CONFIGS[scenario](n_agents=30)))
    assert policy._topology is None  # the closed form needed no cliques (Coverage: the degrees only)
    topology = policy.last_topology()
    assert topology is not None
    assert topology.cliques == build_topology(x.astype(np.float32).astype(np.float64)).cliques
    assert max(len(c) for c in topology.cliques) >= 3
    policy.reset()
    assert policy.last_topology() is None


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), real=st.booleans())
def test_product_coherence_is_that_of_the_outer_product(seed: int, real: bool) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(7, 5)) + (0.0 if real else 1j * rng.normal(size=(7, 5)))
    a[rng.random((7, 5)) < 0.2] = 0.0  # exact zeros: the closed form must not go negative by much
    rho = np.einsum("is,it->ist", a, a.conj())
    np.testing.assert_allclose(product_coherence(a), density_coherence(rho), rtol=0, atol=EXACT)


@pytest.mark.parametrize("seed", range(3))
def test_full_product_densities_are_the_closed_form(seed: int) -> None:
    """What the fast path assumes: the full stages 6–7 return |a><a| and keep the amplitudes."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(30.0, 70.0, size=(40, 2))
    a = rng.normal(size=(40, 5)) + 1j * rng.normal(size=(40, 5))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    full = SpinPolicy(context("coverage", 40), SpinConfig(contraction="full"))
    topology = build_topology(x)
    assert max(topology.by_size) >= 3
    rho = full.clique_densities(a, topology, x)
    np.testing.assert_allclose(rho, np.einsum("is,it->ist", a, a.conj()), rtol=0, atol=EXACT)
    np.testing.assert_allclose(tensor.amplitudes_from_density(rho, a), a, rtol=0, atol=EXACT)


# --------------------------------------------------------------------------- helpers


def reference_mutual_edges(x: np.ndarray, radius: float, k: int) -> set[tuple[int, int]]:
    """Edges kept from both ends of knn_within's lists, by a plain loop."""
    index, mask = knn_within(x, radius, k)
    kept = {(i, int(j)) for i in range(len(x)) for j, m in zip(index[i], mask[i], strict=True) if m}
    return {(i, j) for i, j in kept if i < j and (j, i) in kept}


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 128),
    spread=st.floats(1.0, 150.0),
    k=st.integers(0, 10),
    lattice=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_dense_mutual_graph_matches_the_sorted_lists(n: int, spread: float, k: int, lattice: bool, seed: int) -> None:
    """Sparse, crowded and tied layouts (a lattice gives exactly equal distances at the cap)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, spread, size=(n, 2))
    if lattice:
        x = np.round(x / 5.0) * 5.0
    edges = mutual_knn_edges(x, 15.0, k)
    assert {tuple(e) for e in edges.tolist()} == reference_mutual_edges(x, 15.0, k)
    assert edges.tolist() == sorted(edges.tolist())
    topology = build_topology(x, 15.0, k)
    np.testing.assert_array_equal(topology.degree, np.bincount(edges.ravel(), minlength=n))
    np.testing.assert_array_equal(mutual_degrees(x, 15.0, k), topology.degree)
    assert topology.by_size.keys() == maximal_cliques(n, edges).keys()


@pytest.mark.parametrize("radius", [np.inf, 1e200])
def test_an_unbounded_radius_links_no_agent_to_itself(radius: float) -> None:
    """``radius²`` overflows to inf: every peer is within reach, the agent itself never is."""
    x = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0], [5.0, 0.0]])
    topology = build_topology(x, radius, 8)
    np.testing.assert_array_equal(topology.degree, [3, 3, 3, 3])
    np.testing.assert_array_equal(mutual_degrees(x, radius, 8), topology.degree)
    np.testing.assert_array_equal(mutual_degrees(x, radius, 2), [1, 2, 2, 1])  # the cap: two nearest, kept both ways


def test_kd_tree_edges_are_lexicographic() -> None:
    x = np.random.default_rng(4).uniform(0.0, 120.0, size=(300, 2))
    edges = mutual_knn_edges(x, 15.0, 8)
    assert edges.tolist() == sorted(edges.tolist())
    assert {tuple(e) for e in edges.tolist()} == reference_mutual_edges(x, 15.0, 8)
    np.testing.assert_array_equal(mutual_degrees(x, 15.0, 8), np.bincount(edges.ravel(), minlength=300))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 60), m=st.integers(1, 9), seed=st.integers(0, 2**32 - 1), coarse=st.booleans())
def test_median_over_agents_is_numpy_median_bit_for_bit(n: int, m: int, seed: int, coarse: bool) -> None:
    t = np.random.default_rng(seed).normal(50.0, 20.0, size=(n, m, 2))
    if coarse:  # many equal values
        t = np.round(t / 10.0)
    np.testing.assert_array_equal(_median_over_agents(t), np.median(t, axis=0))
    np.testing.assert_array_equal(consensus(t), np.median(t, axis=0))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 128), m=st.integers(1, 12), seed=st.integers(0, 2**32 - 1), lattice=st.booleans())
def test_compiled_anchor_ranking_is_the_stable_numpy_sort(n: int, m: int, seed: int, lattice: bool) -> None:
    """Gaps ``√(dx² + dy²)`` to the nearest agent, largest first, equal gaps by anchor index
    (a lattice of agents and anchors gives many exactly equal gaps); and each agent's goal is
    its own estimate of ranked anchor ``i mod M``."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 100.0, size=(n, 2))
    anchors = rng.uniform(0.0, 100.0, size=(m, 2))
    if lattice:
        x, anchors = np.round(x / 10.0) * 10.0, np.round(anchors / 10.0) * 10.0
    dx = anchors[:, None, 0] - x[None, :, 0]
    dy = anchors[:, None, 1] - x[None, :, 1]
    expected = np.argsort(-np.sqrt(dx * dx + dy * dy).min(axis=1), kind="stable")
    np.testing.assert_array_equal(anchor_ranking(x, anchors), expected)
    estimates = anchors + rng.normal(0.0, 0.5, size=(n, m, 2))
    order = np.argsort(
        -np.sqrt(((np.median(estimates, axis=0)[:, None] - x[None]) ** 2).sum(-1)).min(axis=1), kind="stable"
    )
    chosen = order[np.arange(n) % m]
    np.testing.assert_array_equal(ranked_anchor_goals(x, estimates), estimates[np.arange(n), chosen])


@pytest.mark.parametrize("n", [1, 7, 10, 100])
def test_cached_ring_is_the_formula_and_read_only(n: int) -> None:
    angle = 2.0 * np.pi * np.arange(n) / n
    target = np.array([3.0, -4.0])
    expected = target + 9.0 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    np.testing.assert_array_equal(tracking_ring(target, n, 9.0), expected)
    out = tracking_ring(target, n, 9.0)
    out += 1.0  # the result is the caller's to change; the cache is not
    np.testing.assert_array_equal(tracking_ring(target, n, 9.0), expected)
