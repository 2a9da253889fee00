"""Closed-loop replay: SPIN on the env, from the prototype's recorded starts, reproduces its episodes.

Each recorded SPIN episode is replayed from its first state: SPIN acts on the float32
observations the env gives, and the env (default ``exclusion="sequential"``) steps. Where the
targets are static (Coverage, MultiGoal) the episode runs through ``env.reset(options=...)``;
the Tracking target moves on the recorded path, so it is fed to the same pure functions the
env uses. Tracking and Coverage follow the recording to 1e-3 over all 120 steps; MultiGoal's
goal-slot ranks flip on float32 rounding, so there the final metric is compared.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import spin_envs
import spin_policies
from spin_envs import core
from spin_envs.config import TrackingConfig

GOLDEN = np.load(Path(__file__).parents[1] / "data" / "golden_prototype_n10.npz")


def trace(scenario: str, trial: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    key = f"{scenario}_spin_trial{trial}"
    return GOLDEN[f"{key}_positions"], GOLDEN[f"{key}_velocities"], GOLDEN[f"{key}_targets"]


@pytest.mark.parametrize("trial", range(3))
def test_tracking_replay_follows_the_recording(trial: int) -> None:
    pos, vel, tgt = trace("tracking", trial)
    env = spin_envs.make("tracking")
    policy = spin_policies.make("spin", env)
    cfg = TrackingConfig()
    x, v = pos[0].copy(), vel[0].copy()
    for t in range(120):
        actions = policy.act_array(core.build_observations(x, v, tgt[t], cfg))
        x, v = core.step_dynamics(x, v, actions, cfg)
        assert np.abs(x - pos[t + 1]).max() < 1e-3, t


@pytest.mark.parametrize("scenario", ["coverage", "multi_goal"])
@pytest.mark.parametrize("trial", range(3))
def test_static_target_replay_through_the_env(scenario: str, trial: int) -> None:
    pos, vel, tgt = trace(scenario, trial)
    env = spin_envs.make(scenario, reward_mode="zero")
    policy = spin_policies.make("spin", env)
    obs, _ = env.reset(seed=0, options={"positions": pos[0], "velocities": vel[0], "targets": tgt[0]})
    policy.reset()
    for _ in range(120):
        obs, *_ = env.step(policy.act(obs))
    final = env.unwrapped.positions
    if scenario == "coverage":
        assert np.abs(final - pos[120]).max() < 1e-3
    else:
        recorded = np.linalg.norm(pos[120][:, None] - tgt[120][None], axis=-1).min(axis=1).mean()
        assert abs(env.unwrapped.task_metric() - recorded) < 0.05
