"""A TorchRL env over ``E`` copies of one swarm scenario, stepped as one batched world.

:class:`BatchedSwarmEnv` sits on :class:`spin_envs.world.BatchedWorld` directly: one
compiled array step advances every copy and agent, and the stacked ``(E, N, ·)`` arrays go
into one tensordict with one conversion per step.

Keys (batch size ``(E,)``, agent dimension ``N`` under ``"agents"``)::

    ("agents", "observation")  (E, N, obs_dim)  float32, raw arena units
    ("agents", "action")       (E, N, 5)        float32 in [0, 1]
    ("agents", "reward")       (E, N, 1)        float32, the team reward for every agent
    "state"                    (E, state_dim)   float32, ``SwarmEnv.state()``
    "done" / "terminated" / "truncated"  (E, 1) bool; terminated is always False

With ``agent_credit=True`` agent ``i`` is credited for its own part of the team reward
``R`` (the scenario's :meth:`~spin_envs.scenarios.base.Scenario.agent_credit`), so that
its action is no longer drowned in the other agents' noise:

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
  ``coverage_credit="centroid"`` pays each agent for being near its Voronoi cell's
  centroid instead (Lloyd's descent direction).

With the env's safety penalties (``overlap_penalty``, ``wall_penalty``: ``spin_envs.contacts``)
the team reward is the task reward less the agents' mean penalty, and each agent's credit is
its share of the task reward less its own penalty: an agent pays for its own contacts only.

Seeding: episode ``j`` (counted over all copies, in reset order) is reset with the
seed ``episode_seed_base + j``; :meth:`set_seed` sets the base, and
:attr:`episode_counter` can be set to resume a stream (see ``docs/mappo.md``). A *shard*
(``shard=(offset, run_copies)``) is the slice ``offset … offset + E − 1`` of a run of
``run_copies`` copies whose episodes are reset a round at a time (one episode per copy):
its ``j``-th episode gets the seed the whole run gives to copy ``offset + j mod E`` in round
``⌊j / E⌋``, so shards on several workers together play exactly the episodes of one env of
``run_copies`` copies (``mappo_training.distributed``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

import spin_envs
from mappo_training.config import COVERAGE_CREDITS
from spin_envs.env import SwarmEnv
from spin_envs.lloyd import voronoi_centroids
from spin_envs.world import BatchedWorld


def credit_rewards_batch(
    world: BatchedWorld, team_reward: np.ndarray, coverage_credit: str = "difference"
) -> np.ndarray:
    """Per-agent rewards ``(E, N)`` for the current true state of every copy (see the module doc).

    With safety penalties (``overlap_penalty``, ``wall_penalty``) each agent's share of the
    task reward is charged its own penalty of the step (``world.penalties``), so the mean over
    agents is the team reward the world returned.

    Args:
        world: The batched world.
        team_reward: ``(E,)`` the scenario's team rewards of the step, before the safety
            penalties (``world.task_reward``; the same as the step's reward without them).
        coverage_credit: ``"difference"`` or ``"centroid"`` (the latter only for a scenario
            with a coverage lattice).
    """
    scenario, cfg = world.scenario, world.config
    if coverage_credit == "centroid" and scenario.target_kind == "anchor":
        lattice = scenario.lattice(cfg)
        centroid = np.stack([voronoi_centroids(p, lattice) for p in world.positions])
        gap = np.linalg.norm(world.positions - centroid, axis=2)
        credit = team_reward[:, None] - gap / (10.0 * cfg.scale)
    else:
        credit = np.asarray(scenario.agent_credit(world.positions, world.targets, team_reward, cfg))
    return credit if world.penalties is None else credit - world.penalties


def credit_rewards(env: SwarmEnv, team_reward: float, coverage_credit: str = "difference") -> np.ndarray:
    """Per-agent rewards ``(N,)`` of a single env's current state (:func:`credit_rewards_batch` with ``E = 1``)."""
    return credit_rewards_batch(env.unwrapped.world, np.array([team_reward]), coverage_credit)[0]


class BatchedSwarmEnv(EnvBase):
    """``E`` independent copies of a spin_envs scenario as one batched TorchRL env.

    Args:
        scenario: A registered env id or short scenario name (``spin_envs.scenario_names()``).
        n_envs: Number of copies ``E`` (the batch size).
        seed: Base of the per-episode seeds (``None``: unseeded generators).
        agent_credit: Give each agent its own share of the team reward (see the module doc).
        coverage_credit: Coverage's credit, ``"difference"`` or ``"centroid"``.
        shard: ``(offset, run_copies)`` when these copies are a slice of a larger run's.
        threads: Threads of the world's compiled kernels (``None``: auto, see
            :class:`spin_envs.world.BatchedWorld`); the results do not depend on it.
        **overrides: Scenario config fields (``n_agents=…``) and fault levels (``attrition_rate=…``);
            under attrition a copy whose agents have all failed is terminated, and a failed
            agent's observation row is zeros (its actions are ignored).
    """

    def __init__(
        self,
        scenario: str,
        n_envs: int = 1,
        seed: int | None = None,
        agent_credit: bool = False,
        coverage_credit: str = "difference",
        shard: tuple[int, int] | None = None,
        threads: int | None = None,
        **overrides: Any,
    ) -> None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs={n_envs!r} is invalid: expected an integer >= 1")
        offset, run_copies = shard if shard is not None else (0, n_envs)
        if not (0 <= offset and offset + n_envs <= run_copies):
            raise ValueError(
                f"shard={shard!r} is invalid: expected (offset, run_copies) with 0 <= offset and "
                f"offset + n_envs <= run_copies (n_envs={n_envs})"
            )
        self.shard = (int(offset), int(run_copies))
        super().__init__(batch_size=torch.Size([n_envs]), device="cpu")
        # A one-copy env describes the spaces; the copies themselves live in ``world``.
        self.template: SwarmEnv = spin_envs.make(scenario, **overrides).unwrapped
        base = self.template
        self.world = BatchedWorld(base.scenario, base.config, n_envs, threads=threads, faults=base.world.faults)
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
        self._make_specs(base)

    @property
    def config(self) -> Any:
        """The scenario config shared by every copy."""
        return self.world.config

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
        offset, run_copies = self.shard
        rounds, copy = divmod(self.episode_counter, self.n_envs)
        seed = self.episode_seed_base + rounds * run_copies + offset + copy
        self.episode_counter += 1
        return seed

    # -------------------------------------------------------------- reset/step
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        copies = np.arange(self.n_envs)
        if tensordict is not None and "_reset" in tensordict.keys():
            copies = np.flatnonzero(tensordict.get("_reset").reshape(self.n_envs).numpy())
        # Copies that are not reset keep their current observation.
        obs = self.world.reset(copies, [self._next_seed() for _ in copies.tolist()])
        flags = torch.zeros(self.n_envs, 1, dtype=torch.bool)
        return TensorDict(
            {
                "agents": TensorDict(
                    {"observation": torch.from_numpy(obs.copy())}, batch_size=(self.n_envs, self.n_agents)
                ),
                "state": torch.from_numpy(self.world.state()),
                "done": flags,
                "terminated": flags.clone(),
                "truncated": flags.clone(),
            },
            batch_size=self.batch_size,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get(("agents", "action")).detach().numpy()
        obs, team_reward, truncated = self.world.step(actions)
        if self.agent_credit:
            reward = credit_rewards_batch(self.world, self.world.task_reward, self.coverage_credit).astype(np.float32)
        else:
            reward = np.repeat(team_reward.astype(np.float32)[:, None], self.n_agents, axis=1)
        trunc = torch.from_numpy(truncated.copy()).unsqueeze(-1)
        term = torch.from_numpy(self.world.terminated.copy()).unsqueeze(-1)
        return TensorDict(
            {
                "agents": TensorDict(
                    {"observation": torch.from_numpy(obs.copy()), "reward": torch.from_numpy(reward).unsqueeze(-1)},
                    batch_size=(self.n_envs, self.n_agents),
                ),
                "state": torch.from_numpy(self.world.state()),
                "done": trunc | term,
                "terminated": term,
                "truncated": trunc,
            },
            batch_size=self.batch_size,
        )

    # --------------------------------------------------------------- evaluation
    def task_metrics(self) -> np.ndarray:
        """``(E,)`` primary task metric of each copy's true state."""
        return self.world.task_metric()

    def positions(self) -> np.ndarray:
        """``(E, N, 2)`` true positions of every copy."""
        return self.world.positions.copy()
