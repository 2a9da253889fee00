"""A centralised single-agent :class:`gymnasium.Env` view of a swarm env.

The observation is the joint observation ``(N, obs_dim)``, the action the joint
action ``(N, 5)``; the reward is the team reward (every agent's reward is the same),
``terminated`` is ``True`` once every agent has failed (attrition; never otherwise) and
``truncated`` becomes ``True`` after ``max_cycles`` steps. A failed agent's row of the
observation is all zeros and its row of the action is ignored. The parallel env underneath draws from this view's
``np_random``, so ``gymnasium``'s seeding rules hold.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from spin_envs.env import SwarmEnv


class CentralizedSwarmEnv(gymnasium.Env):
    """Joint-observation, joint-action view of a :class:`SwarmEnv`.

    Args:
        parallel_env: The spin_envs parallel env to view (possibly stress-wrapped).
    """

    def __init__(self, parallel_env: Any) -> None:
        self.parallel_env = parallel_env
        base: SwarmEnv = parallel_env.unwrapped
        self._base = base
        n = base.config.n_agents
        agent_space = base.observation_space(base.possible_agents[0])
        self.observation_space = spaces.Box(
            np.broadcast_to(agent_space.low, (n, base.obs_dim)).copy(),
            np.broadcast_to(agent_space.high, (n, base.obs_dim)).copy(),
            dtype=np.float32,
        )
        self.action_space = spaces.Box(0.0, 1.0, (n, 5), np.float32)
        self.metadata = dict(base.metadata)
        self.render_mode = base.render_mode
        self._wrapped = parallel_env is not base

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        # The parallel env draws from this view's generator.
        self._base.np_random = self.np_random
        if seed is not None:
            self._base.world.seed_streams(0, seed)
        if self._wrapped:
            if seed is not None:
                layer = self.parallel_env
                while layer is not self._base:
                    if hasattr(layer, "seed_stress"):
                        layer.seed_stress(seed)
                    layer = layer.env
            obs, _ = self.parallel_env.reset(seed=None, options=options)
            return self._stack(obs), {}
        return self._base.reset_arrays(options=options).copy(), {}

    def step(self, action: NDArray[np.floating]) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        base = self._base
        if self._wrapped:
            rows = np.asarray(action)
            live = self.parallel_env.agents
            obs, rewards, _, truncs, _ = self.parallel_env.step({a: rows[base._index[a]] for a in live})
            first = live[0]
            return self._stack(obs), float(rewards[first]), bool(base.world.terminated[0]), bool(truncs[first]), {}
        obs, reward, truncated = base.step_arrays(action)
        return obs.copy(), reward, bool(base.world.terminated[0]), truncated, {}

    def _stack(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        # Agents that failed in an earlier step are not in the dict: their rows stay zero.
        out = np.zeros((self._base.config.n_agents, self._base.obs_dim), np.float32)
        for agent, row in obs.items():
            out[self._base._index[agent]] = row
        return out

    def render(self) -> NDArray[np.uint8] | None:
        return self._base.render()

    def close(self) -> None:
        self.parallel_env.close()
