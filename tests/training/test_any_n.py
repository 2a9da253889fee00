"""Networks for any swarm size (one critic at two ``N``, the nearest-first target order) and the
fast defaults of ``TrainConfig``."""

from __future__ import annotations

import pytest
import torch

import spin_envs
from mappo_training.config import SCENARIO_DEFAULTS, TrainConfig
from mappo_training.networks import CriticNet, NearestFirstTargets, env_info_of


def _state_and_obs(scenario: str, n_agents: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    env = spin_envs.make(scenario, n_agents=n_agents)
    obs = env.reset_arrays(seed=seed)
    return torch.as_tensor(env.state(), dtype=torch.float32), torch.as_tensor(obs, dtype=torch.float32)


def _permuted_state(state: torch.Tensor, n: int, perm: torch.Tensor) -> torch.Tensor:
    pos, vel, rest = state[: 2 * n].view(n, 2), state[2 * n : 4 * n].view(n, 2), state[4 * n :]
    return torch.cat([pos[perm].reshape(-1), vel[perm].reshape(-1), rest])


@pytest.mark.parametrize("scenario", ["tracking", "multi_goal", "coverage"])
@pytest.mark.parametrize("per_agent", [True, False])
def test_one_critic_values_two_swarm_sizes(scenario, per_agent):
    torch.manual_seed(0)
    info = env_info_of(spin_envs.make(scenario))
    critic = CriticNet(info, cells=32, depth=2, per_agent=per_agent, pool_cells=16)
    for n in (10, 50):
        state, obs = _state_and_obs(scenario, n, seed=3)
        value = critic(state, obs)
        assert value.shape == (n, 1) and bool(torch.isfinite(value).all())
        batched = critic(state.expand(4, 3, -1), obs.expand(4, 3, n, -1))  # leading dims pass through
        assert batched.shape == (4, 3, n, 1)
        torch.testing.assert_close(batched[2, 1], value)
        # Agents are exchangeable: permuting them permutes their values (and leaves a team value alone).
        perm = torch.randperm(n, generator=torch.Generator().manual_seed(n))
        torch.testing.assert_close(critic(_permuted_state(state, n, perm), obs[perm]), value[perm])
        if not per_agent:
            torch.testing.assert_close(value, value[:1].expand(n, 1))
    # The parameters do not depend on N: a critic built for N = 50 takes the N = 10 weights as they are.
    wide = CriticNet(env_info_of(spin_envs.make(scenario, n_agents=50)), 32, 2, per_agent, 16)
    wide.load_state_dict(critic.state_dict())
    state, obs = _state_and_obs(scenario, 50, seed=4)
    torch.testing.assert_close(wide(state, obs), critic(state, obs))


def test_critic_names_a_state_of_the_wrong_size():
    critic = CriticNet(env_info_of(spin_envs.make("tracking")), 8, 1, per_agent=False, pool_cells=4)
    with pytest.raises(ValueError, match=r"state of size 6 is invalid: expected 4N \+ 2M \+ 1 with M=1"):
        critic(torch.zeros(6))
    with pytest.raises(ValueError, match="obs=None is invalid"):
        CriticNet(env_info_of(spin_envs.make("tracking")), 8, 1, per_agent=True)(torch.zeros(43))


def test_trainer_at_one_n_gives_a_critic_for_another(tmp_path):
    from mappo_training.trainer import Trainer

    from .conftest import tiny_config

    small = Trainer(tiny_config("multi_goal", iterations=1, n_agents=6), tmp_path / "a")
    large = Trainer(tiny_config("multi_goal", iterations=1, n_agents=20), tmp_path / "b")
    large.critic.module.load_state_dict(small.critic.module.state_dict())
    large.actor_net.load_state_dict(small.actor_net.state_dict())


def test_fast_defaults():
    """The defaults that train Tracking and Multi-Goal from scratch in minutes on one thread (docs/mappo.md)."""
    cfg = TrainConfig()
    assert (cfg.n_agents, cfg.n_envs, cfg.max_cycles) == (10, 32, 120)
    assert cfg.frames_per_batch == 3840 and cfg.total_frames == 230_400 and cfg.n_iterations == 60
    assert (cfg.ppo_epochs, cfg.minibatch_frames, cfg.lr, cfg.gamma) == (4, 480, 1.5e-3, 0.95)
    assert (cfg.actor_cells, cfg.critic_cells, cfg.critic_pool_cells) == (64, 64, 32)
    assert cfg.snapshots == 0 and cfg.snapshot_iterations == ()


def test_nearest_first_targets_is_a_sorted_copy_of_the_target_slots():
    env = spin_envs.make("multi_goal", n_agents=12)
    obs = torch.as_tensor(env.reset_arrays(seed=5), dtype=torch.float32)  # (N, obs_dim), targets in slots 4…9
    out = NearestFirstTargets(env.n_targets, env.config.k_max)(obs.expand(2, -1, -1))[1]
    assert out.shape == obs.shape
    torch.testing.assert_close(out[:, :4], obs[:, :4], rtol=0, atol=0)
    torch.testing.assert_close(out[:, 10:], obs[:, 10:], rtol=0, atol=0)
    for i in range(obs.shape[0]):  # a Python reference: sort the agent's (dx, dy) pairs by length
        pairs = sorted(obs[i, 4:10].view(3, 2).tolist(), key=lambda p: p[0] ** 2 + p[1] ** 2)
        assert out[i, 4:10].view(3, 2).tolist() == pairs
    tied = torch.tensor([[0.0, 0.0, 0.0, 0.0, 3.0, 4.0, -4.0, 3.0, 0.0, 1.0]])  # two targets at distance 5
    ranked = NearestFirstTargets(3, 0)(tied)[0, 4:].view(3, 2).tolist()
    assert ranked == [[0.0, 1.0], [3.0, 4.0], [-4.0, 3.0]]  # ties keep target order


def test_scenario_defaults_apply_to_new_configs():
    multi_goal = TrainConfig.for_scenario("multi_goal")
    assert (multi_goal.actor_features, multi_goal.lr) == ("nearest_first", 1e-3)
    assert TrainConfig.for_scenario("multi_goal", actor_features="none").actor_features == "none"
    assert TrainConfig.for_scenario("tracking") == TrainConfig(scenario="tracking")
    assert set(SCENARIO_DEFAULTS) <= set(spin_envs.scenario_names())
