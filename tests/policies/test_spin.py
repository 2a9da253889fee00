"""SPIN: equivalence with the prototype's traces, the product no-op, interference, invariants."""

from __future__ import annotations

import itertools
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

import spin_envs
import spin_policies
from spin_envs.config import WorldConfig
from spin_envs.core import build_observations
from spin_policies import tensor
from spin_policies.base import PolicyContext
from spin_policies.fields import repulsion
from spin_policies.spin import SpinConfig, SpinPolicy, reweight, uniform_amplitudes
from spin_policies.topology import build_topology, knn_within, mutual_knn_edges

GOLDEN = np.load(Path(__file__).parents[1] / "data" / "golden_prototype_n10.npz")
N_TARGETS = {"tracking": 1, "coverage": 9, "multi_goal": 3}
SCENARIOS = list(N_TARGETS)


def context(scenario: str, n: int = 10, arena: float = 100.0) -> PolicyContext:
    return PolicyContext(scenario, n, N_TARGETS[scenario], 8, arena, 15.0, tuple(f"agent_{i}" for i in range(n)))


@pytest.mark.parametrize("scenario,trial", list(itertools.product(SCENARIOS, range(3))))
def test_product_mode_reproduces_prototype_actions(scenario: str, trial: int) -> None:
    key = f"{scenario}_spin_trial{trial}"
    pos, vel, tgt, act = (GOLDEN[f"{key}_{part}"] for part in ("positions", "velocities", "targets", "actions"))
    policy = SpinPolicy(context(scenario), SpinConfig(coupling="product", mapper="paper"))
    cfg = WorldConfig()
    worst = 0.0
    for t in range(len(act)):
        obs = build_observations(pos[t], vel[t], tgt[t], cfg)
        worst = max(worst, float(np.abs(policy.act_array(obs) - act[t]).max()))
    # float32 observations set the floor: the prototype itself differs by up to 3.5e-4.
    assert worst < 1e-3


def random_state(seed: int, n: int = 10):
    env = spin_envs.make("spin/Coverage-v0", n_agents=n)
    env.reset(seed=seed)
    base = env.unwrapped
    return base.positions, base.targets


@pytest.mark.parametrize("seed", range(5))
def test_product_tensor_layer_leaves_p_unchanged(seed: int) -> None:
    positions, _ = random_state(seed, 25)
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(25, 5)) + 1j * rng.normal(size=(25, 5))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    policy = SpinPolicy(context("coverage", 25, 100 * np.sqrt(2.5)), SpinConfig(coupling="product"))
    topology = build_topology(positions)
    assert max(len(c) for c in topology.cliques) >= 2  # the test must exercise real cliques
    rho = policy.clique_densities(a, topology, positions)
    new = tensor.amplitudes_from_density(rho, a)
    np.testing.assert_allclose(np.abs(new) ** 2, np.abs(a) ** 2, atol=1e-12)
    np.testing.assert_allclose(rho, np.einsum("is,it->ist", a, a.conj()), atol=1e-12)


def test_interference_changes_p_only_when_phases_depend_on_behaviour() -> None:
    rng = np.random.default_rng(3)
    amps = rng.uniform(0.2, 1.0, size=(4, 3, 5)) * np.exp(1j * rng.uniform(0, 2 * np.pi, size=(4, 3, 5)))
    amps /= np.linalg.norm(amps, axis=2, keepdims=True)
    product = np.abs(amps) ** 2
    constant = np.full((4, 3, 5), 0.7)  # same phase for every behaviour: a global phase per member
    varying = np.zeros((4, 3, 5))
    varying[..., 4] = np.pi / 3  # Tracking's θ(pin) = π/m
    for theta, changes in ((constant, False), (varying, True)):
        cores = tensor.interference_cores_batched(amps, amps * np.exp(1j * theta), 0.5)
        diag = np.real(np.diagonal(tensor.mps_one_site_densities_batched(cores), axis1=-2, axis2=-1))
        assert (np.abs(diag - product).max() > 1e-3) == changes


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_interference_rollout_differs_from_product(scenario: str) -> None:
    finals = {}
    for coupling in ("product", "interference"):
        env = spin_envs.make(scenario, reward_mode="zero")
        policy = spin_policies.make("spin", env, coupling=coupling)
        obs, _ = env.reset(seed=7)
        policy.reset(seed=7)
        for _ in range(40):
            obs, *_ = env.step(policy.act(obs))
        finals[coupling] = env.unwrapped.positions
    assert np.abs(finals["product"] - finals["interference"]).max() > 1e-3


@pytest.mark.slow
@pytest.mark.parametrize(
    "scenario,n,coupling", list(itertools.product(SCENARIOS, [1, 10, 100], ["product", "interference"]))
)
def test_actions_in_space_and_deterministic(scenario: str, n: int, coupling: str) -> None:
    arena = 100.0 * max(1.0, np.sqrt(n / 10))
    runs = []
    for _ in range(2):
        env = spin_envs.make(scenario, n_agents=n, arena_size=arena)
        policy = spin_policies.make("spin", env, coupling=coupling)
        obs, _ = env.reset(seed=11)
        policy.reset(seed=11)
        trace = []
        for _ in range(15):
            actions = policy.act(obs)
            for agent, a in actions.items():
                assert env.action_space(agent).contains(a), (agent, a)
            dist = policy.behaviour_distribution()
            np.testing.assert_allclose(dist.sum(axis=1), 1.0, atol=1e-9)
            trace.append(np.stack(list(actions.values())))
            obs, *_ = env.step(actions)
        runs.append(np.stack(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_reset_restores_uniform_amplitudes() -> None:
    env = spin_envs.make("tracking")
    policy = spin_policies.make("spin", env)
    obs, _ = env.reset(seed=0)
    policy.act(obs)
    assert not np.allclose(policy.amplitudes, uniform_amplitudes(10))
    policy.reset()
    np.testing.assert_array_equal(policy.amplitudes, uniform_amplitudes(10))


def test_repulsion_matches_plain_loop_and_cutoff() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 100, size=(30, 2))
    ref = np.zeros((30, 2))
    for i in range(30):
        for j in range(30):
            if i != j:
                d = np.linalg.norm(x[i] - x[j])
                ref[i] += (x[i] - x[j]) * np.exp(-d / 15.0) / max(d, 1.0)
    np.testing.assert_allclose(repulsion(x, 15.0, "dense"), ref, atol=1e-12)
    np.testing.assert_allclose(repulsion(x, 15.0, "pairs", cutoff=1e6), ref, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("arena", [300.0, 1000.0])
def test_repulsion_mesh_and_pairs_close_to_exact(arena: float) -> None:
    rng = np.random.default_rng(2)
    x = rng.uniform(0, arena, size=(2500, 2))
    exact = repulsion(x, 15.0, "dense")
    # Truncation at 10ℓ drops terms below e^-10 each; the mesh's stated accuracy is ~0.03.
    assert np.abs(repulsion(x, 15.0, "pairs") - exact).max() < 0.01
    assert np.abs(repulsion(x, 15.0, "mesh") - exact).max() < 0.06
    assert np.median(np.linalg.norm(exact, axis=1)) > 0.3


def test_reweight_bounded_ratio_against_formula() -> None:
    rng = np.random.default_rng(1)
    a = uniform_amplitudes(6)
    nu = rng.dirichlet(np.ones(5), size=6)
    out = reweight(a, nu, 5.0, 0.15)
    ref = a * np.exp((np.minimum(np.sqrt(nu / 0.2), 5.0) - 1.0) * 0.15)
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)
    np.testing.assert_allclose(out, ref, atol=1e-14)


@pytest.mark.parametrize("seed", range(4))
def test_topology_matches_networkx_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 200 if seed % 2 else 40  # dense and KD-tree paths
    x = rng.uniform(0, 60 if n == 40 else 150, size=(n, 2))
    index, mask = knn_within(x, 15.0, 8)
    keep = {(i, int(j)) for i in range(n) for j, m in zip(index[i], mask[i], strict=True) if m}
    graph = nx.Graph()
    graph.add_nodes_from(range(n))
    graph.add_edges_from((i, j) for i, j in keep if (j, i) in keep)
    edges = mutual_knn_edges(x, 15.0, 8)
    assert {tuple(e) for e in edges.tolist()} == {tuple(sorted(e)) for e in graph.edges}
    ref = sorted(tuple(sorted(c)) for c in nx.find_cliques(graph))
    assert build_topology(x).cliques == ref


def test_wrong_observations_raise() -> None:
    env = spin_envs.make("tracking")
    policy = spin_policies.make("spin", env)
    other = spin_envs.make("multi_goal")
    obs, _ = other.reset(seed=0)
    with pytest.raises(ValueError, match="size"):
        policy.act(obs)
    obs, _ = env.reset(seed=0)
    del obs["agent_3"]
    with pytest.raises(ValueError, match="agent_3"):
        policy.act(obs)
    with pytest.raises(ValueError, match="coupling"):
        spin_policies.make("spin", env, coupling="entangled")
    with pytest.raises(TypeError, match="copling"):
        spin_policies.make("spin", env, copling="product")
