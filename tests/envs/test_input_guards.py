"""The envs' remaining guards from the rejecting side, each with its exact message.

A copy stepped before its reset, actions of a non-numeric dtype, a name that is no agent, a
stress wrapper around an env that is not ours and a registration of something that is not a
scenario are refused, naming the value; the step inside each passes.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from pettingzoo.classic import rps_v2

import spin_envs
from spin_envs.config import TrackingConfig
from spin_envs.scenarios.tracking import Tracking
from spin_envs.world import BatchedWorld
from spin_envs.wrappers import CoordinateDropout, GaussianObservationNoise


def test_a_copy_stepped_before_its_reset_is_named() -> None:
    world = BatchedWorld(Tracking(), TrackingConfig(n_agents=3), num_envs=3)
    world.reset(copies=[0, 2], seeds=[1, 2])
    message = "step() called on copy 1 before reset() or after it was truncated; call reset() first"
    with pytest.raises(RuntimeError, match=f"^{re.escape(message)}$"):
        world.step(np.zeros((3, 3, 5)))
    world.step(np.zeros((3, 3, 5)), reset=np.array([False, True, False]))  # copy 1 resets instead: allowed
    world.step(np.zeros((3, 3, 5)))


@pytest.mark.parametrize("dtype", [object, "U1", "datetime64[s]"])
def test_actions_of_a_non_numeric_dtype_are_refused(dtype: str) -> None:
    env = spin_envs.make("tracking", n_agents=2)
    env.reset(seed=0)
    actions = np.zeros((2, 5)).astype(dtype)
    message = f"actions have dtype {actions.dtype}: expected real numbers in [0, 1]"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        env.unwrapped.step_arrays(actions)
    env.unwrapped.step_arrays(np.zeros((2, 5), dtype=bool))  # booleans are numbers 0 and 1


def test_a_name_that_is_no_agent_is_refused_listing_the_agents() -> None:
    env = spin_envs.make("tracking", n_agents=4)
    with pytest.raises(KeyError, match=re.escape("unknown agent 'agent_4': expected one of agent_0 … agent_3")):
        env.action_space("agent_4")
    assert env.action_space("agent_3").shape == (5,)


@pytest.mark.parametrize("wrapper", [GaussianObservationNoise, CoordinateDropout])
def test_a_stress_wrapper_refuses_an_env_that_is_not_ours(wrapper: type) -> None:
    other = rps_v2.parallel_env()
    with pytest.raises(TypeError, match=f"^{wrapper.__name__} wraps spin_envs environments, got raw_env$"):
        wrapper(other, 0.1)
    wrapper(spin_envs.make("tracking"), 0.1)


def test_registering_something_that_is_not_a_scenario_is_refused() -> None:
    with pytest.raises(TypeError, match="^scenario must be a spin_envs Scenario, got TrackingConfig$"):
        spin_envs.register("test/NotAScenario-v0", TrackingConfig())
    assert "test/NotAScenario-v0" not in spin_envs.REGISTRY
