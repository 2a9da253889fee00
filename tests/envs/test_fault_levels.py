"""Fault levels as options: level 0 is the plain env bit for bit, every bound is accepted on
the bound and refused one float step outside with the option's name, value and range, faults
compose with noise and dropout, and each copy of a vector env draws the single env's faults."""

from __future__ import annotations

import math
import re
from typing import Any

import gymnasium
import numpy as np
import pytest

import spin_envs
from spin_envs.config import FaultConfig

ZERO = {"attrition_rate": 0.0, "stuck_rate": 0.0, "byzantine_rate": 0.0, "obs_delay": 0, "link_loss": 0.0}
RATES = ["attrition_rate", "stuck_rate", "byzantine_rate", "link_loss"]
ALL = {"attrition_rate": 0.5, "stuck_rate": 0.3, "byzantine_rate": 0.3, "obs_delay": 2, "link_loss": 0.3}


def up(x: float) -> float:
    return math.nextafter(x, math.inf)


def down(x: float) -> float:
    return math.nextafter(x, -math.inf)


def exactly(message: str) -> str:
    return f"^{re.escape(message)}$"


# ------------------------------------------------------------------ level 0
@pytest.mark.parametrize("stress", [{}, {"noise_sigma": 0.5, "dropout_rate": 0.2}], ids=["plain", "stressed"])
def test_level_zero_is_the_plain_env_bit_for_bit(env_id: str, stress: dict[str, float]) -> None:
    plain = spin_envs.make(env_id, max_cycles=25, **stress)
    zero = spin_envs.make(env_id, max_cycles=25, **stress, **ZERO)
    assert zero.unwrapped.world.fault_state is None
    a, info_a = plain.reset(seed=7)
    b, info_b = zero.reset(seed=7)
    rng = np.random.default_rng(7)
    for _ in range(25):
        assert a.keys() == b.keys() and info_a == info_b
        for agent in a:
            np.testing.assert_array_equal(a[agent], b[agent])
        act = {agent: rng.random(5) for agent in plain.agents}
        a, ra, ta, tra, info_a = plain.step(act)
        b, rb, tb, trb, info_b = zero.step(act)
        assert (ra, ta, tra) == (rb, tb, trb)
    assert not plain.agents and not zero.agents


def test_level_zero_is_the_plain_vector_env_bit_for_bit(env_id: str) -> None:
    plain = spin_envs.make_vec(env_id, num_envs=3, max_cycles=6, noise_sigma=0.3)
    zero = spin_envs.make_vec(env_id, num_envs=3, max_cycles=6, noise_sigma=0.3, **ZERO)
    out_a, out_b = plain.reset(seed=1), zero.reset(seed=1)
    assert out_a[1] == out_b[1] == {}
    rng = np.random.default_rng(1)
    for _ in range(14):  # two episodes and their autoresets
        np.testing.assert_array_equal(out_a[0], out_b[0])
        act = rng.random((3, plain.config.n_agents, 5))
        out_a, out_b = plain.step(act), zero.step(act)
        for x, y in zip(out_a[:4], out_b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        assert out_a[4].keys() == out_b[4].keys()


# ------------------------------------------------------------------ bounds
@pytest.mark.parametrize("name", RATES)
def test_a_rate_is_accepted_on_both_ends_of_its_range(name: str) -> None:
    for value in (0.0, 1.0, 0, 1):
        assert getattr(FaultConfig(**{name: value}), name) == value
        spin_envs.make("tracking", max_cycles=5, **{name: value}).reset(seed=0)


@pytest.mark.parametrize("name", RATES)
@pytest.mark.parametrize("value", [down(0.0), up(1.0), -1.0, 2.0, math.nan, math.inf, True, "0.5", None])
def test_a_rate_outside_its_range_is_refused_with_its_name_value_and_range(name: str, value: Any) -> None:
    message = exactly(f"{name}={value!r} is invalid: expected a finite number in [0, 1]")
    with pytest.raises(ValueError, match=message):
        FaultConfig(**{name: value})
    with pytest.raises(ValueError, match=message):
        spin_envs.make("coverage", **{name: value})
    with pytest.raises(ValueError, match=message):
        spin_envs.make_vec("coverage", num_envs=2, **{name: value})
    with pytest.raises(ValueError, match=message):
        gymnasium.make("spin/Coverage-v0", **{name: value})


@pytest.mark.parametrize("value", [-1, 1.0, 0.5, True, "2", math.nan])
def test_a_delay_that_is_not_a_whole_number_of_steps_is_refused(value: Any) -> None:
    with pytest.raises(ValueError, match=exactly(f"obs_delay={value!r} is invalid: expected an integer >= 0")):
        FaultConfig(obs_delay=value)


@pytest.mark.parametrize("horizon", [1, 7, 120])
def test_a_delay_is_accepted_up_to_the_episode_length_and_refused_one_step_beyond(horizon: int) -> None:
    env = spin_envs.make("multi_goal", max_cycles=horizon, obs_delay=horizon)
    first = env.reset(seed=0)[0]
    out = env.step({a: np.ones(5) for a in env.agents})[0]
    for agent in out:  # the whole episode repeats the reset observation
        np.testing.assert_array_equal(out[agent], first[agent])
    message = exactly(f"obs_delay={horizon + 1!r} is invalid: expected an integer in [0, max_cycles = {horizon}]")
    for make in (spin_envs.make, spin_envs.make_vec, gymnasium.make):
        with pytest.raises(ValueError, match=message):
            make("spin/MultiGoal-v0", max_cycles=horizon, obs_delay=horizon + 1)


def test_a_misspelt_fault_is_refused_like_any_unknown_option() -> None:
    with pytest.raises(TypeError, match="attrition"):
        spin_envs.make("tracking", attrition=0.1)


def test_a_fault_config_object_and_keyword_levels_combine() -> None:
    env = spin_envs.registry.REGISTRY["spin/Tracking-v0"].env_cls(faults=FaultConfig(stuck_rate=0.2), link_loss=0.1)
    assert env.world.faults == FaultConfig(stuck_rate=0.2, link_loss=0.1)
    with pytest.raises(TypeError, match="faults must be a FaultConfig, got dict"):
        spin_envs.registry.REGISTRY["spin/Tracking-v0"].env_cls(faults={"stuck_rate": 0.2})


# ------------------------------------------------------------------ composition
def test_faults_compose_with_noise_and_dropout_in_the_documented_order() -> None:
    """Failed rows stay all zero and lost slots stay empty under noise and dropout."""
    env = spin_envs.make_vec(
        "coverage", num_envs=20, n_agents=20, arena_size=60.0, max_cycles=30, noise_sigma=2.0, dropout_rate=0.2, **ALL
    )
    lay = env.world.layout
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(25):
        obs, _, terminated, _, infos = env.step(rng.random((20, 20, 5)))
        live = ~terminated
        dead = ~infos["alive"][live]
        assert not obs[live][dead].any()
        peers = obs[..., lay["peers"]].reshape(20, 20, 8, 2)
        empty = obs[..., lay["peer_mask"]] == 0
        assert not peers[empty].any()
    assert 0 < env.alive.mean() < 1


def test_every_copy_draws_the_faults_of_the_single_env_with_its_seed(env_id: str) -> None:
    e, horizon, seed = 3, 9, 21
    cfg = {"n_agents": 12, "arena_size": 50.0, "max_cycles": horizon, **ALL}
    vec = spin_envs.make_vec(env_id, num_envs=e, **cfg)
    singles = [spin_envs.make(env_id, **cfg).unwrapped for _ in range(e)]
    obs, _ = vec.reset(seed=seed)
    ref = [env.reset_arrays(seed=seed + k) for k, env in enumerate(singles)]
    rng = np.random.default_rng(0)
    for _ in range(horizon):
        for k in range(e):
            np.testing.assert_array_equal(obs[k], ref[k])
        act = rng.random((e, 12, 5))
        obs = vec.step(act)[0]
        ref = [env.step_arrays(act[k])[0] for k, env in enumerate(singles)]


def test_the_dict_api_and_the_arrays_api_see_the_same_faults() -> None:
    cfg = {"n_agents": 12, "arena_size": 50.0, "max_cycles": 9, **ALL}
    env = spin_envs.make("coverage", **cfg)
    arrays = spin_envs.make("coverage", **cfg).unwrapped
    obs, _ = env.reset(seed=4)
    rows = arrays.reset_arrays(seed=4)
    rng = np.random.default_rng(0)
    while env.agents:
        for agent, row in obs.items():
            np.testing.assert_array_equal(row, rows[env.unwrapped.possible_agents.index(agent)])
        act = rng.random((12, 5))
        obs = env.step({a: act[i] for i, a in enumerate(env.unwrapped.possible_agents) if a in env.agents})[0]
        rows = arrays.step_arrays(act)[0]


def test_resetting_every_copy_in_any_order_draws_each_copys_own_stream() -> None:
    cfg = {"n_agents": 12, "arena_size": 50.0, "noise_sigma": 0.5, "link_loss": 0.4, "byzantine_rate": 0.5}
    a = spin_envs.make_vec("coverage", num_envs=3, **cfg).world
    b = spin_envs.make_vec("coverage", num_envs=3, **cfg).world
    a.reset(np.array([0, 1, 2]), [4, 5, 6], [None] * 3)
    b.reset(np.array([2, 0, 1]), [6, 4, 5], [None] * 3)
    np.testing.assert_array_equal(a.obs, b.obs)
    act = np.random.default_rng(0).random((3, 12, 5))
    np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
