"""A scenario written in one file outside the package runs through every checker and the vector env."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import spin_envs

USER_FILE = Path(__file__).with_name("user_scenario.py")


@pytest.fixture(scope="module")
def ring_id():
    spec = importlib.util.spec_from_file_location("user_scenario_under_test", USER_FILE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    yield "user/Ring-v0"
    # Other tests iterate over the registered scenarios: leave only the built-in ones.
    spin_envs.deregister("user/Ring-v0")
    del sys.modules[spec.name]
    assert "ring" not in spin_envs.scenario_names()


def test_registered_everywhere(ring_id: str) -> None:
    assert ring_id in spin_envs.REGISTRY and "ring" in spin_envs.scenario_names()
    assert spin_envs.get_scenario("ring").metric.label == "Ring"
    env = spin_envs.make(ring_id)
    assert env.unwrapped.config.max_cycles == 60  # the registered default
    assert spin_envs.make(ring_id, max_cycles=9).unwrapped.config.max_cycles == 9
    with pytest.raises(ValueError, match="already registered"):
        spin_envs.register(ring_id, spin_envs.get_scenario("ring"))
    with pytest.raises(ValueError, match="ring_radius"):
        spin_envs.make(ring_id, ring_radius=80.0)


def test_passes_the_pettingzoo_and_gymnasium_checkers(ring_id: str) -> None:
    parallel_api_test(spin_envs.make(ring_id, noise_sigma=0.5), num_cycles=70)
    check_env(gymnasium.make(ring_id).unwrapped, skip_render_check=True)


def test_runs_batched_and_moves_its_goals(ring_id: str) -> None:
    vec = gymnasium.make_vec(ring_id, num_envs=4, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=3)
    assert obs.shape == (4, 10, 4 + 8 + 24)
    start = vec.world.targets.copy()
    single = spin_envs.make(ring_id).unwrapped
    ref = single.reset_arrays(seed=5)
    np.testing.assert_array_equal(obs[2], ref)
    for _ in range(60):
        obs, reward, _, truncated, _ = vec.step(np.full((4, 10, 5), 0.5))
        ref, single_reward, _ = single.step_arrays(np.full((10, 5), 0.5))
        assert reward[2] == single_reward
    assert truncated.all()
    radius = np.linalg.norm(vec.world.targets - 50.0, axis=-1)
    np.testing.assert_allclose(radius, 30.0)
    assert not np.allclose(vec.world.targets, start)
    np.testing.assert_allclose(vec.task_metric(), -reward * 10.0)
