"""The base install, without the ``render`` extra: what Gymnasium's checker gets and says."""

from __future__ import annotations

import sys

import gymnasium
import pytest
from gymnasium.error import DependencyNotInstalled
from gymnasium.utils.env_checker import check_env

import spin_envs


@pytest.fixture
def no_pygame(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)  # as if the render extra were not installed


def test_check_env_without_pygame_says_which_extra(no_pygame):
    env = gymnasium.make("spin/Tracking-v0", n_agents=4)
    # check_env re-creates the env once per declared render mode, "human" included.
    with pytest.raises(DependencyNotInstalled, match=r"pip install 'spin-bench\[render\]'.*skip_render_check=True"):
        check_env(env.unwrapped)
    check_env(gymnasium.make("spin/Tracking-v0", n_agents=4).unwrapped, skip_render_check=True)


def test_rgb_array_needs_no_pygame(no_pygame):
    env = spin_envs.make("multi_goal", n_agents=4, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape[2] == 3
    human = spin_envs.make("multi_goal", n_agents=4, render_mode="human")
    human.reset(seed=0)
    with pytest.raises(DependencyNotInstalled, match="render_mode='human' needs pygame"):
        human.step({agent: human.action_space(agent).sample() for agent in human.agents})
