"""The batched TorchRL env: specs, agreement with ``SwarmEnv``, partial resets."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

import spin_envs
from mappo_training.batched_env import BatchedSwarmEnv, credit_rewards


@pytest.mark.parametrize("scenario", ["tracking", "coverage", "multi_goal"])
def test_check_env_specs(scenario):
    env = BatchedSwarmEnv(scenario, n_envs=3, seed=7)
    check_env_specs(env)
    td = env.rollout(5)
    n, d = env.n_agents, env.obs_dim
    assert td["agents", "observation"].shape == (3, 5, n, d)
    assert td["next", "agents", "reward"].shape == (3, 5, n, 1)
    assert td["state"].shape == (3, 5, env.state_dim)


def test_matches_swarm_env_step_for_step():
    env = BatchedSwarmEnv("multi_goal", n_envs=2, seed=1000, max_cycles=6)
    refs = [spin_envs.make("multi_goal", max_cycles=6) for _ in range(2)]
    td = env.reset()
    ref_obs = [r.reset_arrays(seed=1000 + k) for k, r in enumerate(refs)]
    rng = np.random.default_rng(0)
    for _step in range(6):
        np.testing.assert_array_equal(td["agents", "observation"].numpy(), np.stack(ref_obs))
        np.testing.assert_array_equal(td["state"].numpy(), np.stack([r.state() for r in refs]))
        action = rng.uniform(0, 1, size=(2, env.n_agents, 5)).astype(np.float32)
        td["agents", "action"] = torch.from_numpy(action)
        out = env.step(td)["next"]
        results = [r.step_arrays(action[k]) for k, r in enumerate(refs)]
        ref_obs = [o for o, _, _ in results]
        for k, (_, reward, truncated) in enumerate(results):
            assert torch.all(out["agents", "reward"][k] == np.float32(reward))
            assert bool(out["truncated"][k]) == truncated == bool(out["done"][k])
            assert not bool(out["terminated"][k])
        td = out
    assert bool(td["done"].all())


def test_partial_reset_only_resets_flagged_copies():
    env = BatchedSwarmEnv("tracking", n_envs=3, seed=5)
    td = env.reset()
    td["agents", "action"] = torch.full((3, env.n_agents, 5), 0.5)
    td = env.step(td)["next"]
    before = td["agents", "observation"].clone()
    td.set("_reset", torch.tensor([[False], [True], [False]]))  # as the collector passes it
    out = env.reset(td)
    after = out["agents", "observation"]
    assert torch.equal(after[0], before[0]) and torch.equal(after[2], before[2])
    assert not torch.equal(after[1], before[1])
    assert env.episode_counter == 4  # three at the first reset, one more now


def test_rejects_bad_n_envs():
    with pytest.raises(ValueError, match="n_envs"):
        BatchedSwarmEnv("tracking", n_envs=0)


@pytest.mark.parametrize("scenario", ["tracking", "multi_goal"])
def test_agent_credit_keeps_the_team_reward_on_average(scenario):
    team = BatchedSwarmEnv(scenario, n_envs=2, seed=11)
    credit = BatchedSwarmEnv(scenario, n_envs=2, seed=11, agent_credit=True)
    check_env_specs(BatchedSwarmEnv(scenario, n_envs=2, seed=11, agent_credit=True))
    torch.manual_seed(0)
    actions = torch.rand(4, 2, team.n_agents, 5)
    a, b = team.reset(), credit.reset()
    for t in range(4):
        a["agents", "action"], b["agents", "action"] = actions[t], actions[t].clone()
        a, b = team.step(a)["next"], credit.step(b)["next"]
        r_team, r_agent = a["agents", "reward"][..., 0], b["agents", "reward"][..., 0]
        torch.testing.assert_close(r_agent.mean(-1), r_team[:, 0], atol=1e-5, rtol=0)
        assert not torch.allclose(r_agent, r_team)


def test_coverage_credit_is_the_difference_reward():
    env = spin_envs.make("coverage")
    env.reset_arrays(seed=3)
    _, team_reward, _ = env.step_arrays(np.full((10, 5), 0.5))
    credit = credit_rewards(env, team_reward)
    axis = np.linspace(0, 100, env.config.lloyd_lattice)
    lattice = np.array([[x, y] for x in axis for y in axis])
    pos = env.positions

    def reward(points):  # naive reference: −√(mean squared distance to the nearest agent) / 10
        d2 = ((lattice[:, None, :] - points[None, :, :]) ** 2).sum(-1).min(1)
        return -np.sqrt(d2.mean()) / 10

    assert reward(pos) == pytest.approx(team_reward, rel=1e-9)
    expected = [team_reward - reward(np.delete(pos, i, axis=0)) for i in range(10)]
    np.testing.assert_allclose(credit, expected, rtol=1e-9)
    assert (credit >= 0).all()


def test_agent_credit_needs_shaped_rewards():
    with pytest.raises(ValueError, match="agent_credit"):
        BatchedSwarmEnv("coverage", agent_credit=True, reward_mode="zero")


def test_centroid_credit_matches_a_plain_loop() -> None:
    import numpy as np

    import spin_envs
    from mappo_training.batched_env import credit_rewards

    env = spin_envs.make("coverage").unwrapped
    env.reset(seed=4)
    pos, cfg = env.positions, env.config
    axis = np.linspace(0.0, cfg.arena_size, cfg.lloyd_lattice)
    sums, counts = np.zeros((10, 2)), np.zeros(10)
    for x in axis:
        for y in axis:
            owner = int(np.argmin([np.hypot(x - p[0], y - p[1]) for p in pos]))
            sums[owner] += (x, y)
            counts[owner] += 1
    centroid = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], pos)
    expected = -1.0 - np.linalg.norm(pos - centroid, axis=1) / 10.0
    np.testing.assert_allclose(credit_rewards(env, -1.0, "centroid"), expected, atol=1e-12)
