"""SPIN's ablation switches: each at its default is the full pipeline, each off changes its own stage only."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import spin_envs
import spin_policies
from spin_policies.base import control_to_distribution, stack_observations, view_from_array
from spin_policies.fields import repulsion
from spin_policies.spin import ABLATION_PIN, PAPER_GAINS, SpinConfig, SpinPolicy

# Actions of SPIN before the switches existed (N = 10, seed 3, 25 steps, the paper's mapper).
REFERENCE = np.load(Path(__file__).parent / "data" / "spin_reference_actions.npz")
SCENARIOS = ("tracking", "multi_goal", "coverage")
DEFAULTS: dict[str, Any] = {
    "signal_repulsion": True,
    "coverage_modulation": True,
    "reweighting": "bounded",
    "tensor_layer": True,
    "post_modulation": True,
    "mapper": "paper",
}


def rollout(scenario: str, steps: int = 25, seed: int = 3, **options: Any) -> np.ndarray:
    """``(steps, N, 5)`` actions of SPIN with ``options`` on a seeded N = 10 episode."""
    env = spin_envs.make(scenario, n_agents=10)
    policy = spin_policies.make("spin", env, **options)
    obs, _ = env.reset(seed=seed)
    policy.reset(seed)
    actions = []
    for _ in range(steps):
        act = policy.act(obs)
        actions.append(np.stack(list(act.values())))
        obs, *_ = env.step(act)
    return np.stack(actions)


@pytest.mark.parametrize("coupling", ["product", "interference"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_switches_at_their_defaults_are_bit_identical_to_the_reference(scenario: str, coupling: str) -> None:
    actions = rollout(scenario, coupling=coupling, **DEFAULTS)
    np.testing.assert_array_equal(actions, REFERENCE[f"{scenario}_{coupling}"])


@pytest.mark.parametrize(
    "option,value",
    [
        ("signal_repulsion", False),
        ("mapper", "uniform"),
        ("mapper", "signal"),
        ("reweighting", "direct"),
        ("coverage_modulation", False),
        ("post_modulation", False),
        ("tensor_layer", False),
    ],
)
def test_each_switch_changes_coverage(option: str, value: Any) -> None:
    assert np.abs(rollout("coverage", **{option: value}) - REFERENCE["coverage_product"]).max() > 1e-6


@pytest.mark.parametrize("option", ["coverage_modulation", "post_modulation"])
@pytest.mark.parametrize("scenario", ["tracking", "multi_goal"])
def test_coverage_only_stages_change_nothing_elsewhere(scenario: str, option: str) -> None:
    # Stages 3 and 8 exist for anchor targets only.
    np.testing.assert_array_equal(rollout(scenario, **{option: False}), REFERENCE[f"{scenario}_product"])


@pytest.mark.parametrize("scenario", ["tracking", "multi_goal"])
def test_no_tensor_layer_is_the_product_state_whatever_the_coupling(scenario: str) -> None:
    # Without stages 5-7 the coupling has nothing to act on; product mode already skips them.
    np.testing.assert_array_equal(
        rollout(scenario, coupling="interference", tensor_layer=False), REFERENCE[f"{scenario}_product"]
    )
    assert np.abs(REFERENCE[f"{scenario}_interference"] - REFERENCE[f"{scenario}_product"]).max() > 1e-6


def _policy(scenario: str, **options: Any) -> tuple[SpinPolicy, dict]:
    env = spin_envs.make(scenario, n_agents=10)
    policy = spin_policies.make("spin", env, **options)
    obs, _ = env.reset(seed=5)
    policy.reset(5)
    return policy, obs


def _view(policy: SpinPolicy, obs: dict) -> Any:
    return view_from_array(stack_observations(obs, policy.context), policy.context)


def test_signal_without_repulsion_is_the_attraction_term_alone() -> None:
    full, obs = _policy("multi_goal")
    bare, _ = _policy("multi_goal", signal_repulsion=False)
    view = _view(full, obs)
    x = view.positions
    rep = repulsion(x, full.config.repulsion_length, full.config.repulsion_method)
    np.testing.assert_allclose(bare.signal(view), full.signal(view) - PAPER_GAINS["multi_goal"].repulsion * rep)


def test_ablation_mappers_are_uniform_or_read_the_signal() -> None:
    s = np.array([[3.0, -4.0], [0.0, 0.0], [-1.0, 2.0]])
    uniform, _ = _policy("tracking", mapper="uniform")
    direct, _ = _policy("tracking", mapper="signal")
    np.testing.assert_array_equal(uniform.mapper(s), np.full((3, 5), 0.2))
    np.testing.assert_allclose(direct.mapper(s), control_to_distribution(s, ABLATION_PIN))
    np.testing.assert_allclose(direct.mapper(s).sum(axis=1), 1.0)


def test_direct_reweighting_sets_amplitudes_from_the_target_measure() -> None:
    # Tracking has no stage 3, and product mode keeps the amplitudes: |a|² is the mapper's ν.
    policy, obs = _policy("tracking", reweighting="direct")
    policy.act(obs)
    nu = policy.mapper(policy.signal(_view(policy, obs)))
    np.testing.assert_allclose(np.abs(policy.amplitudes) ** 2, nu / nu.sum(axis=1, keepdims=True), atol=1e-12)
    # No memory: the same observation gives the same amplitudes again.
    first = policy.amplitudes
    policy.act(obs)
    np.testing.assert_array_equal(policy.amplitudes, first)


@pytest.mark.parametrize(
    "option,value,allowed",
    [
        ("mapper", "none", "'paper', 'trained', 'uniform' or 'signal'"),
        ("reweighting", "off", "'bounded' or 'direct'"),
        ("tensor_layer", 0, "True or False"),
        ("post_modulation", "no", "True or False"),
    ],
)
def test_bad_switch_values_are_named(option: str, value: Any, allowed: str) -> None:
    with pytest.raises(ValueError, match=f"{option}={value!r} is invalid: expected {allowed}"):
        SpinConfig(**{option: value})
