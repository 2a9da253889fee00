"""The policies' guards from the refusing side, with exact messages, and their range ends accepted:
observation checks in ``spin_policies.base``, construction, and the baselines' configs."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pytest

import spin_envs
import spin_policies
from spin_policies.apf import ApfConfig, ApfGains
from spin_policies.base import PolicyContext, checked_observations, resolve_scenario, stack_observations
from spin_policies.cbba import CbbaConfig, CbbaSlots
from spin_policies.lloyd import LloydConfig, LloydPolicy
from spin_policies.random_policy import RandomConfig
from spin_policies.spin import SpinConfig

BELOW_ONE = math.nextafter(1.0, 0.0)


def exactly(message: str) -> str:
    return f"^{re.escape(message)}$"


@pytest.fixture(scope="module")
def ctx() -> PolicyContext:
    return PolicyContext.from_env(spin_envs.make("tracking"))


def test_stack_observations_refuses_with_exact_messages(ctx: PolicyContext) -> None:
    obs, _ = spin_envs.make("tracking").reset(seed=0)
    with pytest.raises(ValueError, match=exactly("observations must be a dict keyed by agent, got list")):
        stack_observations([], ctx)
    extra = {**obs, "agent_10": obs["agent_0"]}
    message = "observations do not match this policy's 10 agents (tracking): missing [], unknown ['agent_10']"
    with pytest.raises(ValueError, match=exactly(message)):
        stack_observations(extra, ctx)
    short = {**obs, "agent_4": obs["agent_4"][:-1]}
    with pytest.raises(ValueError, match=exactly("observations have inconsistent shapes: expected (30,) each")):
        stack_observations(short, ctx)
    wide = {a: np.append(o, 0.0) for a, o in obs.items()}
    message = "observations have size (31,): this policy was built for tracking with 1 targets and k_max=8 (size 30)"
    with pytest.raises(ValueError, match=exactly(message)):
        stack_observations(wide, ctx)
    assert stack_observations(obs, ctx).shape == (10, 30)


def test_checked_observations_names_shape_and_entry(ctx: PolicyContext) -> None:
    message = "observations have shape (10, 29): this policy was built for tracking with N=10 (expected (10, 30))"
    with pytest.raises(ValueError, match=exactly(message)):
        checked_observations(np.zeros((10, 29)), ctx)
    bad = np.zeros((10, 30))
    bad[9, 29] = -np.inf
    message = "observation of agent_9 has -inf at entry 29: expected finite values (the envs never emit NaN or inf)"
    with pytest.raises(ValueError, match=exactly(message)):
        checked_observations(bad, ctx)
    # the largest finite values are finite (their sum overflows, the exact check clears it)
    big = np.full((10, 30), np.finfo(np.float64).max)
    with np.errstate(over="ignore"):
        assert checked_observations(big, ctx).shape == (10, 30)


def test_construction_guards(ctx: PolicyContext) -> None:
    env = spin_envs.make("tracking")
    message = "unknown policy 'lloyds': expected one of " + str(sorted(spin_policies.POLICIES))
    with pytest.raises(ValueError, match=exactly(message)):
        spin_policies.make("lloyds", env)
    with pytest.raises(TypeError, match=exactly("config must be a LloydConfig, got ApfConfig")):
        LloydPolicy(ctx, ApfConfig())
    with pytest.raises(TypeError, match=re.escape("unknown option(s) ['gian'] for LloydConfig; valid options: [")):
        spin_policies.make("lloyd", env, gian=1.0)

    class Foreign:
        unwrapped = None

    with pytest.raises(TypeError, match=exactly("expected a spin_envs environment, got Foreign")):
        PolicyContext.from_env(Foreign())
    with pytest.raises(TypeError, match=exactly("expected a spin_envs environment, got object")):
        PolicyContext.from_env(object())  # no .unwrapped at all: the same error, not an AttributeError
    names = spin_envs.scenario_names()
    with pytest.raises(
        ValueError, match=exactly(f"scenario='soccer' is invalid: expected one of {names} or a registered id")
    ):
        resolve_scenario("soccer")
    assert resolve_scenario("spin/Coverage-v0").name == "coverage"


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda: ApfGains(-1e-12, 1.0, 1.0, 0.1),
            "ApfGains.attraction=-1e-12 is invalid: expected a finite number >= 0",
        ),
        (lambda: ApfGains(1.0, math.nan, 1.0, 0.1), "ApfGains.repulsion=nan is invalid: expected a finite number >= 0"),
        (lambda: ApfGains(1.0, 1.0, 1.0, 1.0), "ApfGains.pin=1.0 is invalid: expected a number in [0, 1)"),
        (
            lambda: ApfConfig(repulsion_radius=0.0),
            "ApfConfig.repulsion_radius=0.0 is invalid: expected a finite number > 0",
        ),
        (lambda: ApfConfig(boundary_margin=0), "ApfConfig.boundary_margin=0 is invalid: expected a finite number > 0"),
        (lambda: ApfConfig(slot_radius=-1.0), "ApfConfig.slot_radius=-1.0 is invalid: expected a finite number >= 0"),
        (lambda: CbbaSlots(-1.0, 0.1), "CbbaSlots.radius=-1.0 is invalid: expected a finite number in [0.0, inf]"),
        (lambda: CbbaSlots(1.0, 1.0), "CbbaSlots.pin=1.0 is invalid: expected a finite number in [0.0, 1.0)"),
        (lambda: CbbaConfig(bid_pin=1.0), "CbbaConfig.bid_pin=1.0 is invalid: expected a finite number in [0.0, 1.0)"),
        (
            lambda: CbbaConfig(boundary_margin=0.0),
            "CbbaConfig.boundary_margin=0.0 is invalid: expected a finite number in [1e-09, inf]",
        ),
        (
            lambda: CbbaConfig(repulsion=-0.5),
            "CbbaConfig.repulsion=-0.5 is invalid: expected a finite number in [0.0, inf]",
        ),
        (lambda: CbbaConfig(consensus_rounds=0), "CbbaConfig.consensus_rounds=0 is invalid: expected an integer >= 1"),
        (lambda: CbbaConfig(dense_max=-1), "CbbaConfig.dense_max=-1 is invalid: expected an integer >= 0"),
        (lambda: RandomConfig(seed=-1), "RandomConfig.seed=-1 is invalid: expected None or an integer >= 0"),
        (lambda: RandomConfig(seed=True), "RandomConfig.seed=True is invalid: expected None or an integer >= 0"),
        (lambda: SpinConfig(gamma=0.0), "gamma=0.0 is invalid: expected a number > 0"),
        (lambda: SpinConfig(dt=-1.0), "dt=-1.0 is invalid: expected a number > 0"),
        (lambda: SpinConfig(clique_k=0), "clique_k=0 is invalid: expected an integer >= 1"),
        (
            lambda: SpinConfig(coupling_strength=1.0 + 1e-12),
            f"coupling_strength={1.0 + 1e-12!r} is invalid: expected a number in [0, 1]",
        ),
        (
            lambda: SpinConfig(coupling_strength=-1e-12),
            "coupling_strength=-1e-12 is invalid: expected a number in [0, 1]",
        ),
        (
            lambda: SpinConfig(repulsion_method="fft"),
            "repulsion_method='fft' is invalid: expected 'auto', 'dense', 'pairs' or 'mesh'",
        ),
        (lambda: SpinConfig(coupling="sum"), "coupling='sum' is invalid: expected 'product' or 'interference'"),
    ],
)
def test_baseline_configs_refuse_with_the_exact_message(build: Any, message: str) -> None:
    with pytest.raises(ValueError, match=exactly(message)):
        build()


@pytest.mark.parametrize(
    "build",
    [
        lambda: ApfGains(0.0, 0.0, 0.0, 0.0),
        lambda: ApfGains(1.0, 1.0, 1.0, BELOW_ONE),
        lambda: ApfConfig(ring_radius=0.0, slot_radius=0.0, repulsion_radius=1e-300),
        lambda: CbbaSlots(0.0, 0.0),
        lambda: CbbaSlots(1.0, BELOW_ONE),
        lambda: CbbaConfig(bid_pin=0.0, boundary_margin=1e-9, consensus_rounds=1, dense_max=0),
        lambda: RandomConfig(seed=0),
        lambda: RandomConfig(seed=None),
        lambda: SpinConfig(coupling_strength=0.0, clique_k=1),
        lambda: SpinConfig(coupling_strength=1.0),
        lambda: LloydConfig(pin=0.0, lattice=2),
    ],
)
def test_baseline_configs_accept_their_range_ends(build: Any) -> None:
    build()


def test_apf_config_refuses_a_bare_tuple_for_gains() -> None:
    with pytest.raises(TypeError, match=exactly("ApfConfig.tracking must be an ApfGains, got tuple")):
        ApfConfig(tracking=(1.0, 1.0, 1.0, 0.1))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=exactly("CbbaConfig.coverage must be a CbbaSlots, got tuple")):
        CbbaConfig(coverage=(1.0, 0.1))  # type: ignore[arg-type]
