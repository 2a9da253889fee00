"""``MappoPolicy``: the policy protocol, actions in the box, refusal of mismatched checkpoints,
the warning outside the validated swarm sizes."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import spin_envs
import spin_policies
from mappo_training.checkpoint import (
    CheckpointError,
    OutOfRangeWarning,
    load_checkpoint,
    policy_payload,
    save_checkpoint,
)
from mappo_training.config import SHIPPED_VALIDATED_N
from mappo_training.policy import MappoPolicy, shipped_checkpoint

from .conftest import tiny_config

# The session's trained run is made once per worker: one worker runs the modules that read it.
pytestmark = pytest.mark.xdist_group("trained_run")


@pytest.fixture(scope="module")
def policy_file(trained_run, tmp_path_factory):
    path = tmp_path_factory.mktemp("policy") / "tracking.pt"
    save_checkpoint(policy_payload(load_checkpoint(trained_run[0] / "checkpoint.pt")), path)
    return path


@pytest.mark.parametrize("which", ["train", "policy"])
def test_actions_lie_in_the_action_space(trained_run, policy_file, which):
    path = trained_run[0] / "checkpoint.pt" if which == "train" else policy_file
    env = spin_envs.make("tracking")
    policy = MappoPolicy.from_checkpoint(path, env)
    policy.reset(seed=100)
    obs, _ = env.reset(seed=100)
    space = env.action_space("agent_0")
    for _ in range(10):
        actions = policy.act(obs)
        assert set(actions) == set(env.agents)
        assert all(a.shape == (5,) and a.dtype == np.float32 and space.contains(a) for a in actions.values())
        obs, *_ = env.step(actions)
    assert policy.behaviour_distribution() is None
    arr = policy.act_array(np.stack([obs[a] for a in env.possible_agents]))
    assert arr.shape == (10, 5) and arr.min() >= 0 and arr.max() <= 1


def test_sampling_mode_is_seeded_and_in_the_box(policy_file):
    env = spin_envs.make("tracking")
    obs = env.reset_arrays(seed=101)
    policy = MappoPolicy.from_checkpoint(policy_file, env, deterministic=False)
    policy.reset(seed=1)
    a = policy.act_array(obs)
    policy.reset(seed=1)
    np.testing.assert_array_equal(a, policy.act_array(obs))
    assert a.min() >= 0 and a.max() <= 1


def test_refuses_other_scenario_and_observation_size(policy_file):
    with pytest.raises(CheckpointError, match="not on scenario 'multi_goal'"):
        MappoPolicy.from_checkpoint(policy_file, spin_envs.make("multi_goal"))
    with pytest.raises(CheckpointError, match="observation size"):
        MappoPolicy.from_checkpoint(policy_file, spin_envs.make("tracking", k_max=4))
    with pytest.raises(TypeError, match="unknown option"):
        MappoPolicy.from_checkpoint(policy_file, spin_envs.make("tracking"), temperature=2.0)


def test_other_n_or_arena_warns_and_runs(policy_file):
    env12 = spin_envs.make("tracking", n_agents=12)
    with pytest.warns(OutOfRangeWarning, match=r"validated on N = 10 … 10, not on N=12"):
        wide = MappoPolicy.from_checkpoint(policy_file, env12)
    assert wide.act_array(env12.reset_arrays(seed=0)).shape == (12, 5)
    with pytest.warns(OutOfRangeWarning, match=r"trained in arena_size=100, not 150"):
        MappoPolicy.from_checkpoint(policy_file, spin_envs.make("tracking", arena_size=150.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the caller's acknowledgement silences it
        MappoPolicy.from_checkpoint(policy_file, env12, allow_other_n=True)


def test_validated_range_is_recorded_and_checked(policy_file, tmp_path):
    ranged = tmp_path / "ranged.pt"
    save_checkpoint(policy_payload(load_checkpoint(policy_file), validated_n=(10, 50)), ranged)
    assert load_checkpoint(ranged)["validated_n"] == [10, 50]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy = MappoPolicy.from_checkpoint(ranged, spin_envs.make("tracking", n_agents=50))
    assert policy.validated_n == (10, 50)
    with pytest.warns(OutOfRangeWarning, match=r"validated on N = 10 … 50, not on N=51"):
        spin_policies.make("mappo", spin_envs.make("tracking", n_agents=51), checkpoint=str(ranged))
    payload = {**load_checkpoint(ranged), "validated_n": [50, 10]}
    with pytest.raises(CheckpointError, match=r"validated_n=\[50, 10\], expected \[low, high\]"):
        save_checkpoint(payload, tmp_path / "bad.pt")


def test_wrong_observations_raise(policy_file):
    policy = MappoPolicy.from_checkpoint(policy_file)
    with pytest.raises(ValueError, match="expected"):
        policy.act_array(np.zeros((9, 30), np.float32))
    with pytest.raises(ValueError, match="missing"):
        policy.act({"agent_0": np.zeros(30, np.float32)})


@pytest.mark.parametrize("scenario", ["tracking", "coverage", "multi_goal"])
def test_shipped_checkpoints_load_through_the_factory(scenario):
    shipped_checkpoint(scenario)  # raises CheckpointError if the package lacks it
    env = spin_envs.make(scenario)
    policy = spin_policies.make("mappo", env)
    obs, _ = env.reset(seed=100)
    actions = policy.act(obs)
    assert all(env.action_space(a).contains(v) for a, v in actions.items())
    # Each file records the swarm sizes it was validated on, and the torch-free copy agrees.
    assert (
        policy.validated_n
        == SHIPPED_VALIDATED_N[scenario]
        == tuple(load_checkpoint(shipped_checkpoint(scenario))["validated_n"])
    )
    low, high = policy.validated_n
    for n in (low, high):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            big = spin_envs.make(scenario, n_agents=n)
            assert spin_policies.make("mappo", big).act_array(big.reset_arrays(seed=0)).shape == (n, 5)
    with pytest.warns(OutOfRangeWarning, match=f"not on N={high + 1}"):
        spin_policies.make("mappo", spin_envs.make(scenario, n_agents=high + 1))


def test_for_env_accepts_an_explicit_checkpoint(policy_file):
    policy = MappoPolicy.for_env(spin_envs.make("tracking"), checkpoint=str(policy_file))
    assert policy.trained_iteration == tiny_config().n_iterations
