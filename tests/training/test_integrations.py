"""Other trainers on spin_envs: TorchRL's stock Gymnasium wrappers, an RLlib PPO run with one shared policy,
and BenchMARL's import error.

BenchMARL's own tests live in tests/benchmarl (they need the ``[benchmarl]`` extra's
environment); here the main environment checks what a user without it is told.
"""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pytest

import spin_envs

from docs_blocks import blocks_run_by, exec_block


def test_benchmarl_task_without_benchmarl_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "benchmarl", None)  # as if BenchMARL were not installed
    monkeypatch.delitem(sys.modules, "mappo_training.benchmarl_task", raising=False)
    with pytest.raises(ImportError, match=r"spin-bench\[benchmarl\].*docs/benchmarl.md"):
        importlib.import_module("mappo_training.benchmarl_task")


@pytest.mark.slow  # TorchRL's Gymnasium bindings take seconds to import
def test_torchrl_gym_env_makes_and_rolls_out_a_registered_id(tmp_path):
    from torchrl.envs import GymEnv

    env = GymEnv("spin/Tracking-v0")  # probes with frameskip=, which the config refuses in Python's words
    assert env.reset()["observation"].shape == (10, env.observation_spec["observation"].shape[-1])
    rollout = env.rollout(4)
    assert rollout.batch_size == (4,)
    assert rollout["next", "reward"].shape == (4, 1)
    # The docs' block, as pasted: both stock wrappers, and the shapes it prints.
    (block,) = blocks_run_by(
        "tests/training/test_integrations.py::test_torchrl_gym_env_makes_and_rolls_out_a_registered_id"
    )
    names, printed = exec_block(block, tmp_path)
    assert names["single"].rollout(5)["action"].shape == (5, 10, 5)
    assert printed.strip().endswith("torch.Size([4, 5, 1])"), printed


def test_unknown_config_fields_are_refused_in_pythons_words_too():
    with pytest.raises(TypeError) as err:
        spin_envs.make("tracking", frameskip=1, n_agent=3)
    message = str(err.value)
    assert "unexpected keyword argument 'frameskip'" in message
    assert "unexpected keyword argument 'n_agent'" in message
    assert "unknown option(s) ['frameskip', 'n_agent'] for TrackingConfig" in message
    assert "valid options: ['n_agents', 'arena_size'," in message and message.endswith("Did you mean 'n_agents'?")


@pytest.mark.slow  # TorchRL's Gymnasium bindings take seconds to import
def test_torchrl_gym_wrapper_over_make_vec_needs_same_step_autoreset():
    from torchrl.envs import GymWrapper

    env = GymWrapper(spin_envs.make_vec("spin/Tracking-v0", num_envs=3, max_cycles=3, autoreset_mode="same_step"))
    rollout = env.rollout(5, break_when_any_done=False)  # through a truncation and its reset
    assert rollout.batch_size == (3, 5)
    assert rollout["next", "truncated"][:, 2].all()
    with pytest.raises(RuntimeError, match="SAME_STEP"):
        GymWrapper(spin_envs.make_vec("spin/Tracking-v0", num_envs=3))


@pytest.mark.slow
def test_render_takes_the_mode_that_rllib_passes():
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    frame = ParallelPettingZooEnv(spin_envs.make("tracking", n_agents=3, render_mode="rgb_array")).render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert ParallelPettingZooEnv(spin_envs.make("tracking", n_agents=3)).render() is None
    plain = spin_envs.make("coverage", n_agents=3)
    drawing = spin_envs.make("coverage", n_agents=3, render_mode="rgb_array")
    plain.reset(seed=0)
    drawing.reset(seed=0)
    # An explicit mode renders this call in that mode (PettingZoo's older signature).
    np.testing.assert_array_equal(plain.render("rgb_array"), drawing.render())
    assert plain.render() is None
    with pytest.raises(ValueError, match="mode='ansi' is invalid"):
        plain.render("ansi")


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray runtime at a time, on one worker
def test_rllib_ppo_with_one_shared_policy(ray_runtime, tmp_path):
    # The block joins the suite's Ray runtime (ignore_reinit_error), as it would join a user's.
    (block,) = blocks_run_by("tests/training/test_integrations.py::test_rllib_ppo_with_one_shared_policy")
    names, printed = exec_block(block, tmp_path)
    algo = names["algo"]
    try:
        before = {k: np.array(v, copy=True) for k, v in algo.get_module("shared").get_state().items()}
        result = algo.train()  # a second iteration, to see the weights move
        after = algo.get_module("shared").get_state()
    finally:
        algo.stop()
    assert np.isfinite(float(printed.strip().splitlines()[-1])), printed
    runners = result["env_runners"]
    assert runners["num_env_steps_sampled_lifetime"] == 2 * 200
    # One module serves all four agents: 4 x 200 agent steps per iteration, 8 episodes of 25 steps.
    assert runners["num_module_steps_sampled_lifetime"] == {"shared": 2 * 800}
    assert runners["num_episodes_lifetime"] == 2 * 8 and runners["episode_len_mean"] == 25
    assert np.isfinite(runners["episode_return_mean"]) and runners["episode_return_mean"] < 0
    assert any(not np.array_equal(before[k], np.asarray(after[k])) for k in before)
