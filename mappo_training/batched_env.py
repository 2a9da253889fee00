"""A TorchRL env over ``E`` copies of one swarm scenario, all agents converted at once.

TorchRL's stock ``PettingZooWrapper`` turns every agent's observation, reward and
flag into tensors one agent at a time, which is the collection bottleneck at
``N = 10`` (SPEC §7). :class:`BatchedSwarmEnv` instead calls
``SwarmEnv.reset_arrays`` / ``step_arrays`` on each copy and moves the stacked
``(E, N, ·)`` arrays into one tensordict.

Keys (batch size ``(E,)``, agent dimension ``N`` under ``"agents"``)::

    ("agents", "observation")  (E, N, obs_dim)  float32, raw arena units
    ("agents", "action")       (E, N, 5)        float32 in [0, 1]
    ("agents", "reward")       (E, N, 1)        float32, the team reward for every agent
    "state"                    (E, state_dim)   float32, ``SwarmEnv.state()``
    "done" / "terminated" / "truncated"  (E, 1) bool; terminated is always False

With ``agent_credit=True`` agent ``i`` is credited for its own part of the team reward
``R`` (:func:`credit_rewards`), so that its action is no longer drowned in the other
agents' noise:

* Tracking, MultiGoal: ``R + (D − d_i) / (10·s)``, ``d_i`` the agent's distance to its
  nearest target and ``D`` their mean (the scenario's own ``D``); the mean over agents
  is exactly ``R`` (for Tracking this is ``−d_i / (10·s)``).
* Coverage: the difference reward ``R − R_{−i} ≥ 0`` (Wolpert & Tumer), with
  ``R_{−i} = −√H_{−i} / (10·s)`` the team reward with agent ``i`` removed (its lattice
  points fall to their second-nearest agent): the agent is paid for the coverage that
  only it provides. ``R_{−i}`` does not depend on agent ``i``, so the agent's own
  gradient is that of the team reward, without the other agents' noise in ``R``.
  (Splitting ``H`` into Voronoi cells ``H_i`` instead rewards shrinking one's own cell,
  i.e. crowding, and made training worse; so did adding ``R`` to the difference.)

Seeding: episode ``j`` (counted over all copies, in reset order) is reset with the
seed ``episode_seed_base + j``; :meth:`set_seed` sets the base, and
:attr:`episode_counter` can be set to resume a stream (see ``docs/mappo.md``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from scipy.spatial import cKDTree
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

import spin_envs
from mappo_training.config import COVERAGE_CREDITS
from spin_envs.env import SwarmEnv
from spin_envs.scenarios.base import nearest_distances
from spin_policies.lloyd import voronoi_centroids


def credit_rewards(env: SwarmEnv, team_reward: float, coverage_credit: str = "difference") -> np.ndarray:
    """Per-agent rewards ``(N,)`` for the current true state of ``env`` (see the module doc)."""
    cfg, pos = env.config, env.positions
    if env.scenario_name == "coverage":
        if len(pos) < 2:
            return np.full(len(pos), team_reward)
        axis = np.linspace(0.0, cfg.arena_size, cfg.lloyd_lattice)
        lattice = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
        if coverage_credit == "centroid":
            # Lloyd's descent direction: each agent is paid for being near its cell's centroid.
            centroid = voronoi_centroids(pos, lattice)
            return team_reward - np.linalg.norm(pos - centroid, axis=1) / (10.0 * cfg.scale)
        dist, owner = cKDTree(pos).query(lattice, k=2)
        h = np.mean(dist[:, 0] ** 2)
        # Without agent i, its lattice points fall to their second-nearest agent.
        gain = np.bincount(owner[:, 0], weights=dist[:, 1] ** 2 - dist[:, 0] ** 2, minlength=len(pos))
        h_without = h + gain / len(lattice)
        return (np.sqrt(h_without) - np.sqrt(h)) / (10.0 * cfg.scale)  # R − R_{−i} >= 0
    d = nearest_distances(pos, env.targets)
    return team_reward + (d.mean() - d) / (10.0 * cfg.scale)


class BatchedSwarmEnv(EnvBase):
    """``E`` independent copies of a spin_envs scenario as one batched TorchRL env.

    Args:
        scenario: Env id or short scenario name (``"tracking"``, ``"coverage"``, ``"multi_goal"``).
        n_envs: Number of copies ``E`` (the batch size).
        seed: Base of the per-episode seeds (``None``: unseeded generators).
        **overrides: Scenario config fields, passed to ``spin_envs.make`` (``n_agents=…``).
    """

    def __init__(
        self,
        scenario: str,
        n_envs: int = 1,
        seed: int | None = None,
        agent_credit: bool = False,
        coverage_credit: str = "difference",
        **overrides: Any,
    ) -> None:
        if not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs={n_envs!r} is invalid: expected an integer >= 1")
        super().__init__(batch_size=torch.Size([n_envs]), device="cpu")
        self.copies: list[SwarmEnv] = [spin_envs.make(scenario, **overrides) for _ in range(n_envs)]
        base = self.copies[0]
        self.scenario_name = base.scenario_name
        self.n_envs = n_envs
        self.n_agents = base.config.n_agents
        self.obs_dim = base.obs_dim
        self.state_dim = int(base.state_space.shape[0])
        self.episode_seed_base: int | None = seed
        self.episode_counter = 0
        if agent_credit and base.config.reward_mode != "shaped":
            raise ValueError("agent_credit=True needs reward_mode='shaped' (the shares split the shaped team reward)")
        self.agent_credit = agent_credit
        if coverage_credit not in COVERAGE_CREDITS:
            raise ValueError(
                f"coverage_credit={coverage_credit!r} is invalid: expected one of {list(COVERAGE_CREDITS)}"
            )
        self.coverage_credit = coverage_credit
        self._last_obs = np.zeros((n_envs, self.n_agents, self.obs_dim), np.float32)
        self._make_specs(base)

    @property
    def config(self) -> Any:
        """The scenario config shared by every copy."""
        return self.copies[0].config

    def _make_specs(self, base: SwarmEnv) -> None:
        e, n = self.n_envs, self.n_agents
        obs_space, state_space = base.observation_space(base.possible_agents[0]), base.state_space
        self.observation_spec = Composite(
            agents=Composite(
                observation=Bounded(
                    torch.as_tensor(obs_space.low).expand(e, n, self.obs_dim).clone(),
                    torch.as_tensor(obs_space.high).expand(e, n, self.obs_dim).clone(),
                    shape=(e, n, self.obs_dim),
                    dtype=torch.float32,
                ),
                shape=(e, n),
            ),
            state=Bounded(
                float(state_space.low[0]), float(state_space.high[0]), shape=(e, self.state_dim), dtype=torch.float32
            ),
            shape=(e,),
        )
        self.action_spec = Composite(
            agents=Composite(action=Bounded(0.0, 1.0, shape=(e, n, 5), dtype=torch.float32), shape=(e, n)),
            shape=(e,),
        )
        self.reward_spec = Composite(
            agents=Composite(reward=Unbounded(shape=(e, n, 1), dtype=torch.float32), shape=(e, n)), shape=(e,)
        )
        flag = Categorical(2, shape=(e, 1), dtype=torch.bool)
        self.done_spec = Composite(done=flag.clone(), terminated=flag.clone(), truncated=flag.clone(), shape=(e,))

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        self.episode_seed_base = seed
        self.episode_counter = 0

    def _next_seed(self) -> int | None:
        if self.episode_seed_base is None:
            return None
        seed = self.episode_seed_base + self.episode_counter
        self.episode_counter += 1
        return seed

    # -------------------------------------------------------------- reset/step
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.n_envs).numpy()
        obs = self._last_obs.copy()  # copies that are not reset keep their current observation
        state = np.empty((self.n_envs, self.state_dim), np.float32)
        for k, env in enumerate(self.copies):
            if mask is None or mask[k]:
                obs[k] = env.reset_arrays(seed=self._next_seed())
            state[k] = env.state()
        self._last_obs = obs
        flags = torch.zeros(self.n_envs, 1, dtype=torch.bool)
        return TensorDict(
            {
                "agents": TensorDict({"observation": torch.from_numpy(obs)}, batch_size=(self.n_envs, self.n_agents)),
                "state": torch.from_numpy(state),
                "done": flags,
                "terminated": flags.clone(),
                "truncated": flags.clone(),
            },
            batch_size=self.batch_size,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get(("agents", "action")).detach().numpy()
        obs = np.empty((self.n_envs, self.n_agents, self.obs_dim), np.float32)
        state = np.empty((self.n_envs, self.state_dim), np.float32)
        reward = np.empty((self.n_envs, self.n_agents), np.float32)
        truncated = np.empty(self.n_envs, bool)
        for k, env in enumerate(self.copies):
            obs[k], team_reward, truncated[k] = env.step_arrays(actions[k])
            reward[k] = credit_rewards(env, team_reward, self.coverage_credit) if self.agent_credit else team_reward
            state[k] = env.state()
        self._last_obs = obs
        trunc = torch.from_numpy(truncated).unsqueeze(-1)
        team = torch.from_numpy(reward).unsqueeze(-1)
        return TensorDict(
            {
                "agents": TensorDict(
                    {"observation": torch.from_numpy(obs), "reward": team}, batch_size=(self.n_envs, self.n_agents)
                ),
                "state": torch.from_numpy(state),
                "done": trunc.clone(),
                "terminated": torch.zeros_like(trunc),
                "truncated": trunc,
            },
            batch_size=self.batch_size,
        )

    # --------------------------------------------------------------- evaluation
    def task_metrics(self) -> np.ndarray:
        """``(E,)`` primary task metric of each copy's true state (SPEC §3)."""
        return np.array([env.task_metric() for env in self.copies])

    def positions(self) -> np.ndarray:
        """``(E, N, 2)`` true positions of every copy."""
        return np.stack([env.positions for env in self.copies])
