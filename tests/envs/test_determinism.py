"""Seeded episodes are reproducible end to end; different seeds give different episodes."""

from __future__ import annotations

import numpy as np
import pytest

import spin_envs


def run_episode(env_id: str, stress: dict[str, float], seed: int) -> dict[str, np.ndarray]:
    """A full episode (``max_cycles`` steps, or until every agent failed) under actions drawn from
    a generator seeded like the env; agents that left have zero rows and NaN rewards."""
    env = spin_envs.make(env_id, **stress)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    agents = env.possible_agents
    gone = np.zeros(env.unwrapped.obs_dim, np.float32)
    trace = {"obs": [np.stack([obs[a] for a in agents])], "rewards": [], "states": [env.state()], "positions": []}
    steps = 0
    while env.agents:
        actions = {a: rng.random(5).astype(np.float32) for a in env.agents}
        obs, rewards, terms, truncs, _ = env.step(actions)
        trace["obs"].append(np.stack([obs.get(a, gone) for a in agents]))
        trace["rewards"].append([rewards.get(a, np.nan) for a in agents])
        trace["states"].append(env.state())
        trace["positions"].append(env.unwrapped.positions)
        steps += 1
    finished = steps == env.unwrapped.max_cycles and all(truncs.values())
    assert finished or (steps < env.unwrapped.max_cycles and all(terms.values()))
    return {k: np.asarray(v) for k, v in trace.items()}


@pytest.mark.slow
def test_same_seed_same_episode(env_id: str, stress: dict[str, float]) -> None:
    first = run_episode(env_id, stress, seed=11)
    second = run_episode(env_id, stress, seed=11)
    for key in first:
        np.testing.assert_array_equal(first[key], second[key], err_msg=key)


@pytest.mark.slow
def test_different_seed_different_episode(env_id: str, stress: dict[str, float]) -> None:
    first = run_episode(env_id, stress, seed=11)
    other = run_episode(env_id, stress, seed=12)
    assert not np.array_equal(first["states"][0], other["states"][0])
    assert not np.array_equal(first["obs"][1], other["obs"][1])  # (the last may be all failed, all zeros)


@pytest.mark.slow
@pytest.mark.parametrize("stress", [{"noise_sigma": 1.0}, {"dropout_rate": 0.25}], ids=["noise", "dropout"])
def test_stress_leaves_the_true_state_alone(env_id: str, stress: dict[str, float]) -> None:
    """Wrappers draw from their own generator: the world is the unwrapped one, step for step,
    and only coordinate entries of the observations change."""
    plain = run_episode(env_id, {}, seed=21)
    stressed = run_episode(env_id, stress, seed=21)
    np.testing.assert_array_equal(plain["states"], stressed["states"])
    np.testing.assert_array_equal(plain["rewards"], stressed["rewards"])
    layout = spin_envs.make(env_id).unwrapped.layout
    np.testing.assert_array_equal(plain["obs"][..., layout["peer_mask"]], stressed["obs"][..., layout["peer_mask"]])
    changed = plain["obs"] != stressed["obs"]
    assert changed.any()
    if "dropout_rate" in stress:
        dropped = changed & (stressed["obs"] == 0)
        assert np.array_equal(changed, dropped)  # dropout only zeroes entries
        share = changed[..., :4].mean()
        assert 0.2 < share < 0.3  # own position and velocity are never 0 otherwise
    else:
        noise = (stressed["obs"] - plain["obs"])[..., :4]
        assert abs(noise.std() - 1.0) < 0.05
    # Empty peer slots stay zero-padded under both wrappers.
    peers = stressed["obs"][..., layout["peers"]].reshape(*stressed["obs"].shape[:2], -1, 2)
    empty = stressed["obs"][..., layout["peer_mask"]] == 0
    assert (peers[empty] == 0).all()


def test_reset_without_seed_continues_the_generator(env_id: str) -> None:
    env = spin_envs.make(env_id)
    env.reset(seed=5)
    s1 = env.state()
    env.reset()
    s2 = env.state()
    env.reset(seed=5)
    np.testing.assert_array_equal(env.state(), s1)
    env.reset()
    np.testing.assert_array_equal(env.state(), s2)
    assert not np.array_equal(s1, s2)


def test_gymnasium_seeding(env_id: str) -> None:
    import gymnasium

    a, b = gymnasium.make(env_id), gymnasium.make(env_id)
    obs_a, _ = a.reset(seed=4)
    obs_b, _ = b.reset(seed=4)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert a.unwrapped.np_random is a.unwrapped.parallel_env.unwrapped.np_random
    act = np.full(a.action_space.shape, 0.3, np.float32)
    for _ in range(10):
        obs_a, ra, *_ = a.step(act)
        obs_b, rb, *_ = b.step(act)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert ra == rb
