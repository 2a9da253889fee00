"""Every env id, plain and stress-wrapped, through the checkers of PettingZoo, Gymnasium,
TorchRL and SuperSuit, and through the three ways of creating it."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

import spin_envs
from spin_envs.gym_view import CentralizedSwarmEnv
from spin_envs.wrappers import CoordinateDropout, GaussianObservationNoise

OBS_DIM = {"spin/Tracking-v0": 30, "spin/Coverage-v0": 46, "spin/MultiGoal-v0": 34}
#: Episodes of SHORT steps (12 in the stress variants that set their own), and checkers run for CYCLES steps: past a truncation and its reset,
#: and past the longest observation delay the faults have (a short episode is the same code).
SHORT, CYCLES = 12, 30


@pytest.mark.slow
def test_parallel_api(env_id: str, stress: dict[str, float]) -> None:
    env = spin_envs.make(env_id, **{"max_cycles": SHORT, **stress})
    with warnings.catch_warnings():
        # The checker passes options={"options": 1}; the env ignores unknown keys with a warning.
        warnings.filterwarnings("ignore", message="ignoring unknown reset option")
        parallel_api_test(env, num_cycles=CYCLES)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:ignoring unknown reset option")
def test_aec_api(env_id: str, stress: dict[str, float]) -> None:
    api_test(parallel_to_aec(spin_envs.make(env_id, **{"max_cycles": SHORT, **stress})), num_cycles=CYCLES)


@pytest.mark.slow
def test_gymnasium_checker(env_id: str, stress: dict[str, float]) -> None:
    env = gymnasium.make(env_id, **stress)
    assert isinstance(env.unwrapped, CentralizedSwarmEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports problems as warnings
        check_env(env.unwrapped)
    n = env.unwrapped.parallel_env.unwrapped.config.n_agents
    assert env.observation_space.shape == (n, OBS_DIM[env_id])
    assert env.action_space.shape == (n, 5)
    env.close()


def test_gymnasium_view_matches_parallel_env(env_id: str, stress: dict[str, float]) -> None:
    view = gymnasium.make(env_id, **stress).unwrapped
    par = spin_envs.make(env_id, **stress)
    obs_g, _ = view.reset(seed=3)
    obs_p, _ = par.reset(seed=3)
    np.testing.assert_array_equal(obs_g, np.stack([obs_p[a] for a in par.possible_agents]))
    rng = np.random.default_rng(0)
    gone = np.zeros(par.unwrapped.obs_dim, np.float32)  # the row of an agent that failed earlier
    for _ in range(5):
        act = rng.random((par.unwrapped.config.n_agents, 5)).astype(np.float32)
        live = list(par.agents)
        obs_g, rew_g, term, trunc, _ = view.step(act)
        obs_p, rew_p, terms, _, _ = par.step({a: act[int(a.split("_")[1])] for a in live})
        np.testing.assert_array_equal(obs_g, np.stack([obs_p.get(a, gone) for a in par.possible_agents]))
        assert rew_g == rew_p[live[0]]
        assert term is (not par.agents) and trunc is False
        if term:
            break


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested using version")
@pytest.mark.filterwarnings("ignore:The old environment creation API has been deprecated")
def test_torchrl_wrapper(env_id: str, stress: dict[str, float]) -> None:
    import torch
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    torch.manual_seed(0)
    # Agents that fail leave the env: TorchRL then masks them and ends the episode when all are gone.
    dying = "attrition_rate" in stress
    env = PettingZooWrapper(spin_envs.make(env_id, **stress), use_mask=dying, done_on_any=False if dying else None)
    check_env_specs(env, seed=0)
    rollout = env.rollout(8)
    n = 10
    group = next(iter(env.group_map))
    assert rollout.batch_size == torch.Size([8])
    assert rollout[group, "observation"].shape == (8, n, OBS_DIM[env_id])
    assert rollout["next", group, "reward"].shape == (8, n, 1)
    env.close()


def test_supersuit_vector_env(env_id: str, stress: dict[str, float]) -> None:
    import supersuit as ss

    env = spin_envs.make(env_id, **stress)
    dying = "attrition_rate" in stress
    if dying:  # SuperSuit's vector env needs a fixed agent set: failed agents stay as zero rows
        env = ss.black_death_v3(env)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, num_vec_envs=2, num_cpus=0, base_class="gymnasium")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (20, OBS_DIM[env_id])
    rng = np.random.default_rng(0)
    for _ in range(4):
        obs, rewards, terms, truncs, _ = vec.step(rng.random((20, 5)).astype(np.float32))
        assert obs.shape == (20, OBS_DIM[env_id]) and rewards.shape == (20,)
        assert dying or not terms.any()
        assert not truncs.any()
        assert np.isfinite(obs).all()
    vec.close()


# ------------------------------------------------------------------ creation
@pytest.mark.parametrize("how", ["spin_envs", "pettingzoo", "gymnasium"])
def test_three_ways_to_create_with_overrides(env_id: str, how: str) -> None:
    overrides = {"n_agents": 7, "reward_mode": "zero", "noise_sigma": 0.5}
    if how == "spin_envs":
        env = spin_envs.make(env_id, **overrides)
    elif how == "pettingzoo":
        env = pettingzoo.make("parallel", env_id, **overrides)
    else:
        env = gymnasium.make(env_id, **overrides).unwrapped.parallel_env
    assert isinstance(env, GaussianObservationNoise)
    base = env.unwrapped
    assert base.config.n_agents == 7 and base.config.reward_mode == "zero"
    obs, _ = env.reset(seed=0)
    assert len(obs) == 7
    _, rewards, _, _, _ = env.step({a: np.full(5, 0.5, np.float32) for a in env.agents})
    assert set(rewards.values()) == {0.0}


@pytest.mark.parametrize("how", ["spin_envs", "pettingzoo", "gymnasium"])
def test_misspelled_override_raises(env_id: str, how: str) -> None:
    make = {
        "spin_envs": spin_envs.make,
        "pettingzoo": lambda i, **kw: pettingzoo.make("parallel", i, **kw),
        "gymnasium": gymnasium.make,
    }[how]
    with pytest.raises(TypeError, match="n_agent"):
        make(env_id, n_agent=5)


def test_short_names_and_unknown_id() -> None:
    assert spin_envs.make("tracking").unwrapped.scenario_name == "tracking"
    assert spin_envs.make("multi_goal").unwrapped.scenario_name == "multi_goal"
    with pytest.raises(ValueError, match="spin/Tracking-v0"):
        spin_envs.make("spin/Trackin-v0")


def test_wrapper_order_and_stacking(env_id: str) -> None:
    env = spin_envs.make(env_id, noise_sigma=1.0, dropout_rate=0.25)
    assert isinstance(env, CoordinateDropout) and isinstance(env.env, GaussianObservationNoise)
    assert env.unwrapped.__class__ is spin_envs.REGISTRY[env_id].env_cls
    env.max_cycles = 5  # settable through the wrappers (PettingZoo's checkers assign it)
    assert env.unwrapped.max_cycles == 5


def test_registry_listing(capsys: pytest.CaptureFixture[str]) -> None:
    spin_envs.pprint_registry()
    out = capsys.readouterr().out
    for env_id in spin_envs.REGISTRY:
        assert env_id in out
        assert env_id in pettingzoo.parallel_registry
        assert env_id in gymnasium.registry


def test_spaces_are_shared_objects(env_id: str) -> None:
    env = spin_envs.make(env_id)
    assert env.observation_space("agent_0") is env.observation_space("agent_9")
    assert env.action_space("agent_0") is env.action_space("agent_3")
    assert env.observation_space("agent_0").shape == (OBS_DIM[env_id],)
    assert env.action_space("agent_0") == gymnasium.spaces.Box(0.0, 1.0, (5,), np.float32)


def test_flags_are_python_bools(env_id: str) -> None:
    env = spin_envs.make(env_id, max_cycles=3)
    env.reset(seed=0)
    for t in range(3):
        _, _, terms, truncs, _ = env.step({a: np.zeros(5) for a in env.agents})
        assert all(type(x) is bool for x in [*terms.values(), *truncs.values()])
        assert all(truncs.values()) == (t == 2)
    assert env.agents == []
