"""Lloyd's command ``u = gain·(c − x)`` is capped to ``‖u‖ ≤ max_speed``, and an agent on its
centroid holds.

The cap is visible in two places: with ``action_map="proportional"`` the four direction
entries of an action sum to ``(1 − pin)·min(‖u‖, max_speed)/max_speed``, never more than
``1 − pin``; and a command too small to have a direction (``Σ|u| ≤ 1e−12``) keeps the
uniform direction weights, which scaling it up to the cap would turn into a full-thrust move.
The references below compute the Voronoi centroids on the policy's lattice from scratch.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import spin_envs
import spin_policies
from spin_policies.base import PolicyContext
from spin_policies.lloyd import LloydConfig, LloydPolicy

PIN = LloydConfig().pin


def _context(n: int, scenario: str = "coverage") -> PolicyContext:
    env = spin_envs.make(scenario, n_agents=n)
    return PolicyContext.from_env(env)


def _obs(positions: np.ndarray, ctx: PolicyContext) -> np.ndarray:
    """float64 observations holding exactly ``positions`` (the rest zero: no target, no peer)."""
    obs = np.zeros((len(positions), ctx.obs_dim))
    obs[:, :2] = positions
    return obs


def _brute_centroids(x: np.ndarray, arena: float, n: int) -> np.ndarray:
    """Uniform-density centroids of the cells on the policy's lattice of cell centres."""
    side = max(LloydConfig().lattice, math.ceil(8 * math.sqrt(n)))
    axis = (np.arange(side) + 0.5) * (arena / side)
    points = np.array([[a, b] for a in axis for b in axis])
    owner = ((points[:, None, :] - x[None, :, :]) ** 2).sum(-1).argmin(axis=1)
    out = x.copy()
    for i in range(n):
        mine = points[owner == i]
        if len(mine):
            out[i] = mine.mean(axis=0)
    return out


def _expected_proportional(x: np.ndarray, gain: float, max_speed: float, arena: float) -> np.ndarray:
    """The documented proportional action ``[pin, W, E, S, N]`` from scratch."""
    u = gain * (_brute_centroids(x, arena, len(x)) - x)
    speed = np.hypot(u[:, 0], u[:, 1])
    weights = np.stack(
        [np.maximum(u[:, 1], 0), np.maximum(-u[:, 1], 0), np.maximum(u[:, 0], 0), np.maximum(-u[:, 0], 0)], 1
    )
    weights /= weights.sum(axis=1, keepdims=True)
    drive = (1 - PIN) * weights * (np.minimum(speed, max_speed) / max_speed)[:, None]
    n, s, e, w = drive.T
    return np.stack([np.full(len(x), PIN), w, e, s, n], axis=1)


@pytest.mark.parametrize(("gain", "max_speed"), [(0.8, 2.6), (0.05, 2.6), (0.3, 1.0)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_command_never_exceeds_max_speed(gain: float, max_speed: float, seed: int) -> None:
    """Random starts: proportional actions match the capped reference, and their four direction
    entries never sum to more than ``1 − pin`` (that is ``‖u‖ ≤ max_speed``)."""
    env = spin_envs.make("coverage", n_agents=10)
    obs, _ = env.reset(seed=seed)
    policy = spin_policies.make("lloyd", env, gain=gain, max_speed=max_speed, action_map="proportional")
    x = np.stack([obs[a][:2] for a in env.agents]).astype(np.float64)
    actions = policy.act_array(_obs(x, policy.context))
    np.testing.assert_allclose(actions, _expected_proportional(x, gain, max_speed, 100.0), atol=1e-12)
    thrust = actions[:, 1:].sum(axis=1)
    assert (thrust <= (1 - PIN) * (1 + 1e-12)).all()
    np.testing.assert_allclose(actions[:, 0], PIN)


def test_below_the_cap_the_thrust_is_proportional_and_at_or_above_it_saturates() -> None:
    """Three agents whose command is below, exactly at and above the cap (the cap is set to the
    middle one's speed): thrust ``(1 − pin)·min(‖u‖, cap)/cap`` is ``< 1 − pin``, ``1 − pin``, ``1 − pin``."""
    ctx = _context(4)
    x = np.array([[26.0, 25.0], [20.0, 75.0], [85.0, 25.0], [75.0, 75.0]])
    gain = 0.5
    u = gain * (_brute_centroids(x, 100.0, 4) - x)
    speed = np.hypot(u[:, 0], u[:, 1])
    cap = float(speed[1])
    assert speed[0] < cap < speed[2]
    policy = LloydPolicy(ctx, LloydConfig(gain=gain, max_speed=cap, action_map="proportional"))
    actions = policy.act_array(_obs(x, ctx))
    thrust = actions[:, 1:].sum(axis=1)
    np.testing.assert_allclose(thrust[:3], (1 - PIN) * np.array([speed[0] / cap, 1.0, 1.0]), rtol=1e-9)
    np.testing.assert_allclose(actions, _expected_proportional(x, gain, cap, 100.0), atol=1e-9)


@pytest.mark.parametrize("action_map", ["direction", "proportional"])
def test_an_agent_exactly_on_its_centroid_holds(action_map: str) -> None:
    """Four agents at the quadrant centres are each exactly on their centroid: zero command, so the
    direction weights stay uniform and the proportional map drives nowhere."""
    ctx = _context(4)
    x = np.array([[25.0, 25.0], [25.0, 75.0], [75.0, 25.0], [75.0, 75.0]])
    np.testing.assert_array_equal(_brute_centroids(x, 100.0, 4), x)
    policy = LloydPolicy(ctx, LloydConfig(action_map=action_map))
    actions = policy.act_array(_obs(x, ctx))
    np.testing.assert_array_equal(policy.centroids, x)
    np.testing.assert_allclose(policy.behaviour_distribution(), np.tile([0.2375] * 4 + [PIN], (4, 1)))
    if action_map == "proportional":
        np.testing.assert_array_equal(actions, np.tile([PIN, 0.0, 0.0, 0.0, 0.0], (4, 1)))


@pytest.mark.parametrize("action_map", ["direction", "proportional"])
def test_a_command_too_small_to_have_a_direction_is_not_blown_up_to_the_cap(action_map: str) -> None:
    """Agent 0 a few ulps off its centroid: ``‖u‖ ~ 1e−14``. Capping must only ever shrink ``u``, so
    it stays below the direction threshold: uniform weights and no thrust, as on the centroid."""
    ctx = _context(4)
    x = np.array([[25.0, 25.0], [25.0, 75.0], [75.0, 25.0], [75.0, 75.0]])
    x[0, 0] = np.nextafter(np.nextafter(25.0, np.inf), np.inf)
    assert 0 < x[0, 0] - 25.0 < 1e-13
    policy = LloydPolicy(ctx, LloydConfig(action_map=action_map))
    actions = policy.act_array(_obs(x, ctx))
    assert policy.centroids[0, 0] == 25.0
    np.testing.assert_allclose(policy.behaviour_distribution()[0], [0.2375] * 4 + [PIN])
    if action_map == "proportional":
        np.testing.assert_allclose(actions[0], [PIN, 0.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_an_agent_a_little_off_its_centroid_heads_back() -> None:
    """Just above the threshold the direction appears: an agent 1e−3 east of its centroid heads west."""
    ctx = _context(4)
    x = np.array([[25.001, 25.0], [25.0, 75.0], [75.0, 25.0], [75.0, 75.0]])
    policy = LloydPolicy(ctx, LloydConfig())
    policy.act_array(_obs(x, ctx))
    np.testing.assert_allclose(policy.behaviour_distribution()[0], [0.0, 0.0, 0.0, 1 - PIN, PIN])


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"gain": 0.0}, "LloydConfig.gain=0.0 is invalid: expected a finite number > 0"),
        ({"max_speed": -1.0}, "LloydConfig.max_speed=-1.0 is invalid: expected a finite number > 0"),
        ({"max_speed": math.inf}, "LloydConfig.max_speed=inf is invalid: expected a finite number > 0"),
        ({"tracking_sigma": 0}, "LloydConfig.tracking_sigma=0 is invalid: expected a finite number > 0"),
        ({"multi_goal_sigma": True}, "LloydConfig.multi_goal_sigma=True is invalid: expected a finite number > 0"),
        ({"pin": -1e-9}, "LloydConfig.pin=-1e-09 is invalid: expected a finite number >= 0"),
        ({"pin": 1.0}, "LloydConfig.pin=1.0 is invalid: expected a number in [0, 1)"),
        ({"lattice": 1}, "LloydConfig.lattice=1 is invalid: expected an integer >= 2"),
        ({"lattice": 8.0}, "LloydConfig.lattice=8.0 is invalid: expected an integer >= 2"),
        ({"bucket_min": 0}, "LloydConfig.bucket_min=0 is invalid: expected an integer >= 1"),
        ({"action_map": "fast"}, "LloydConfig.action_map='fast' is invalid: expected 'direction' or 'proportional'"),
    ],
)
def test_lloyd_config_refuses_with_the_exact_message(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        LloydConfig(**changes)


@pytest.mark.parametrize(
    "changes",
    [{"pin": 0.0}, {"pin": float(np.nextafter(1.0, 0.0))}, {"lattice": 2}, {"bucket_min": 1}, {"gain": 1e-300}],
)
def test_lloyd_config_accepts_its_range_ends(changes: dict) -> None:
    cfg = LloydConfig(**changes)
    for key, value in changes.items():
        assert getattr(cfg, key) == value
