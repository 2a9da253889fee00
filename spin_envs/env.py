"""``SwarmEnv``: the PettingZoo parallel env shared by the three scenarios."""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from spin_envs import core
from spin_envs.config import WorldConfig
from spin_envs.scenarios.base import FloatArray, Scenario


def build_config(config_cls: type[WorldConfig], config: WorldConfig | None, overrides: dict[str, Any]) -> WorldConfig:
    """Apply keyword overrides to a scenario config; an unknown key is an error."""
    base = config if config is not None else config_cls()
    if not isinstance(base, config_cls):
        raise TypeError(f"config must be a {config_cls.__name__}, got {type(base).__name__}")
    unknown = sorted(set(overrides) - set(config_cls.field_names()))
    if unknown:
        raise TypeError(
            f"unknown option(s) {unknown} for {config_cls.__name__}; valid options: {config_cls.field_names()}"
        )
    return dataclasses.replace(base, **overrides) if overrides else base


class SwarmEnv(ParallelEnv):
    """A swarm of ``N`` point agents in ``[0, L]²`` (SPEC §2); subclassed per scenario.

    Args:
        config: A scenario config; ``None`` takes the paper's defaults.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        **overrides: Config fields to replace (``n_agents=25``, ``reward_mode="zero"``…).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 15, "name": "swarm_v0", "is_parallelizable": True}
    scenario: Scenario

    def __init__(self, config: WorldConfig | None = None, render_mode: str | None = None, **overrides: Any) -> None:
        self.config = build_config(self.scenario.config_cls, config, overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is invalid: expected None or one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        cfg = self.config
        self.possible_agents = [f"agent_{i}" for i in range(cfg.n_agents)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.n_targets = self.scenario.n_targets(cfg)
        self.obs_dim = core.obs_dim(self.n_targets, cfg.k_max)
        self.layout = core.observation_layout(self.n_targets, cfg.k_max)
        self._max_cycles = cfg.max_cycles
        self._obs_space = self._make_obs_space()
        self._act_space = spaces.Box(0.0, 1.0, (5,), np.float32)
        bound = 2.0 * cfg.arena_size
        self.state_space = spaces.Box(-bound, bound, (4 * cfg.n_agents + 2 * self.n_targets + 1,), np.float32)
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None
        self._positions = np.zeros((cfg.n_agents, 2))
        self._velocities = np.zeros((cfg.n_agents, 2))
        self._targets = np.zeros((self.n_targets, 2))
        self._task: dict[str, Any] = {}
        self._t = 0
        self._needs_reset = True
        self._obs_array = np.zeros((cfg.n_agents, self.obs_dim), np.float32)
        self._renderer: Any = None
        self._live: frozenset[str] = frozenset()

    # ----------------------------------------------------------------- spaces
    def _make_obs_space(self) -> spaces.Box:
        # Coordinates get generous bounds so that the stress wrappers keep the
        # space; only the peer mask is confined to [0, 1].
        bound = 2.0 * self.config.arena_size
        low = np.full(self.obs_dim, -bound, np.float32)
        high = np.full(self.obs_dim, bound, np.float32)
        low[self.layout["peer_mask"]], high[self.layout["peer_mask"]] = 0.0, 1.0
        return spaces.Box(low, high, dtype=np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        """The observation space; the same object for every agent and call."""
        self._check_agent(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        """``Box(0, 1, (5,))`` in the order ``[hold, left, right, down, up]``."""
        self._check_agent(agent)
        return self._act_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise KeyError(f"unknown agent {agent!r}: expected one of agent_0 … agent_{self.config.n_agents - 1}")

    @property
    def max_cycles(self) -> int:
        """Horizon; settable (PettingZoo's checkers assign it)."""
        return self._max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        if not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"max_cycles={value!r} is invalid: expected an integer >= 1")
        self._max_cycles = int(value)

    @property
    def np_random(self) -> np.random.Generator:
        """The generator that drives resets."""
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self._np_random = value

    # ----------------------------------------------------------- ground truth
    @property
    def positions(self) -> FloatArray:
        """True positions ``(N, 2)`` (a copy)."""
        return self._positions.copy()

    @property
    def velocities(self) -> FloatArray:
        """True velocities ``(N, 2)`` (a copy)."""
        return self._velocities.copy()

    @property
    def targets(self) -> FloatArray:
        """True targets ``(M, 2)`` at the current step (a copy)."""
        return self._targets.copy()

    @property
    def timestep(self) -> int:
        """Steps taken since the last reset."""
        return self._t

    @property
    def scenario_name(self) -> str:
        """``"tracking"``, ``"coverage"`` or ``"multi_goal"``."""
        return self.scenario.name

    def task_metric(self) -> float:
        """Primary metric of the current true state (SPEC §3)."""
        return self.scenario.task_metric(self._positions, self._targets, self.config)

    def state(self) -> NDArray[np.float32]:
        """Global state: positions (2N), velocities (2N), targets (2M), ``t / max_cycles``."""
        return np.concatenate(
            [self._positions.ravel(), self._velocities.ravel(), self._targets.ravel(), [self._t / self._max_cycles]]
        ).astype(np.float32)

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; see :meth:`reset_arrays` for ``options``.

        Returns:
            ``(observations, infos)``, dicts keyed by agent.
        """
        obs = self.reset_arrays(seed=seed, options=options)
        self.agents = self.possible_agents[:]
        self._live = frozenset(self.agents)
        return self._obs_dict(obs), {a: {} for a in self.agents}

    def reset_arrays(self, seed: int | None = None, options: dict[str, Any] | None = None) -> NDArray[np.float32]:
        """Start an episode and return the stacked observations ``(N, obs_dim)``.

        Args:
            seed: Reseeds the env's generator.
            options: Optional ``{"positions": (N, 2), "velocities": (N, 2), "targets": (M, 2)}``
                to start from a given state (each optional; missing parts are sampled).
                For Tracking, ``targets`` fixes the target at ``t = 0`` and the path keeps
                its sampled amplitudes and phase. Unknown keys are ignored with a
                ``UserWarning``.
        """
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        cfg, rng = self.config, self.np_random
        options = dict(options or {})
        unknown = sorted(map(str, set(options) - {"positions", "velocities", "targets"}))
        if unknown:
            # Ignored rather than rejected: generic tools (PettingZoo's parallel_api_test)
            # pass arbitrary option keys; a warning still catches a misspelling.
            warnings.warn(
                f"ignoring unknown reset option(s) {unknown}: expected 'positions', 'velocities', 'targets'",
                UserWarning,
                stacklevel=2,
            )
        self._positions = core.sample_start(rng, cfg)
        self._task = self.scenario.sample_task(rng, cfg)
        self._velocities = np.zeros((cfg.n_agents, 2))
        if "positions" in options:
            self._positions = self._checked_points("positions", options["positions"], cfg.n_agents, inside=True)
        if "velocities" in options:
            self._velocities = self._checked_points("velocities", options["velocities"], cfg.n_agents, inside=False)
        if "targets" in options:
            given = self._checked_points("targets", options["targets"], self.n_targets, inside=True)
            self._task = self.scenario.task_from_targets(given, self._task, cfg)
        self._t = 0
        self._targets = self.scenario.targets_at(self._task, 0, cfg)
        self._needs_reset = False
        self._obs_array = core.build_observations(self._positions, self._velocities, self._targets, cfg)
        return self._obs_array

    def _checked_points(self, name: str, value: Any, count: int, inside: bool) -> FloatArray:
        arr = np.array(value, dtype=np.float64)
        if arr.shape != (count, 2):
            raise ValueError(f"options[{name!r}] has shape {arr.shape}: expected ({count}, 2)")
        if not np.isfinite(arr).all():
            raise ValueError(f"options[{name!r}] contains NaN or inf")
        if inside and ((arr < 0).any() or (arr > self.config.arena_size).any()):
            raise ValueError(f"options[{name!r}] has points outside the arena [0, {self.config.arena_size}]²")
        return arr

    # ------------------------------------------------------------------- step
    def step(self, actions: dict[str, Any]):
        """Advance every agent one step.

        Args:
            actions: ``{agent: (5,) array}`` for every live agent, in ``[0, 1]``.

        Returns:
            ``(observations, rewards, terminations, truncations, infos)`` dicts.
        """
        batch = self._actions_to_array(actions)
        obs, reward, truncated = self.step_arrays(batch)
        agents = self.agents
        rewards = dict.fromkeys(agents, reward)
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, truncated)
        observations = self._obs_dict(obs)
        infos = {a: {} for a in agents}
        if truncated:
            self.agents = []
            self._live = frozenset()
        return observations, rewards, terminations, truncations, infos

    def step_arrays(self, actions: NDArray[np.floating]) -> tuple[NDArray[np.float32], float, bool]:
        """Batched step on stacked arrays (the fast path used by trainers).

        Args:
            actions: ``(N, 5)`` actions, order ``[hold, left, right, down, up]``.

        Returns:
            ``(observations (N, obs_dim), team_reward, truncated)``; ``truncated`` is a Python bool.
        """
        if self._needs_reset:
            raise RuntimeError("step() called before reset() or after the episode was truncated; call reset() first")
        cfg = self.config
        a = self._validated(np.asarray(actions, dtype=np.float64))
        self._positions, self._velocities, cache = core.step_dynamics_cached(self._positions, self._velocities, a, cfg)
        self._t += 1
        self._targets = self.scenario.targets_at(self._task, self._t, cfg)
        self._obs_array = core.build_observations(self._positions, self._velocities, self._targets, cfg, cache)
        reward = 0.0 if cfg.reward_mode == "zero" else float(self.scenario.reward(self._positions, self._targets, cfg))
        truncated = bool(self._t >= self._max_cycles)
        self._needs_reset = truncated
        if self.render_mode == "human":
            self.render()
        return self._obs_array, reward, truncated

    def _actions_to_array(self, actions: dict[str, Any]) -> NDArray[np.float64]:
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        if self._needs_reset:
            raise RuntimeError("step() called before reset() or after the episode was truncated; call reset() first")
        if len(actions) != len(self.agents) or actions.keys() != self._live:
            missing = sorted(set(self.agents) - actions.keys(), key=self._sort_key)
            extra = sorted(map(str, actions.keys() - set(self.agents)))
            raise ValueError(f"actions keys do not match the live agents: missing {missing[:10]}, unknown {extra[:10]}")
        try:
            # One conversion of the whole list is several times faster than stacking rows.
            batch = np.array([actions[a] for a in self.agents], dtype=np.float64)
        except (ValueError, TypeError):
            batch = None
        if batch is None or batch.shape != (len(self.agents), 5):
            for a in self.agents:
                shape = np.shape(actions[a])
                if shape != (5,):
                    raise ValueError(f"action of {a} has shape {shape}: expected (5,)") from None
            for a in self.agents:
                try:
                    np.asarray(actions[a], dtype=np.float64)
                except (ValueError, TypeError) as err:
                    raise ValueError(f"action of {a} is not numeric ({err}): expected 5 numbers in [0, 1]") from None
            batch = np.stack([np.asarray(actions[a], dtype=np.float64) for a in self.agents])
        return batch

    def _sort_key(self, agent: str) -> int:
        return self._index.get(agent, -1)

    def _validated(self, a: NDArray[np.float64]) -> NDArray[np.float64]:
        n = self.config.n_agents
        if a.shape != (n, 5):
            raise ValueError(
                f"actions have shape {a.shape}: expected ({n}, 5), one row [hold, left, right, down, up] per agent"
            )
        # Whole-array checks first: row-wise reductions cost more and are only needed to name the agent.
        if not np.isfinite(a).all():
            bad = ~np.isfinite(a).all(axis=1)
            raise ValueError(
                f"action of agent_{int(np.argmax(bad))} contains NaN or inf: expected finite values in [0, 1]"
            )
        if a.min() < 0.0 or a.max() > 1.0:
            if self.config.strict_actions:
                i = int(np.argmax(((a < 0.0) | (a > 1.0)).any(axis=1)))
                raise ValueError(
                    f"action of agent_{i} is {a[i].tolist()}: expected values in [0, 1] (strict_actions=True)"
                )
            a = np.clip(a, 0.0, 1.0)
        return a

    def _obs_dict(self, obs: NDArray[np.float32]) -> dict[str, NDArray[np.float32]]:
        return dict(zip(self.possible_agents, list(obs), strict=True))

    # ----------------------------------------------------------------- render
    def render(self) -> NDArray[np.uint8] | None:
        """``rgb_array``: an ``(H, W, 3)`` uint8 frame; ``human``: a pygame window."""
        if self.render_mode is None:
            return None
        from spin_envs.render import Renderer

        if self._renderer is None:
            cfg = self.config
            self._renderer = Renderer(cfg.arena_size, cfg.body_radius, cfg.sense_radius, k_max=cfg.k_max)
        frame = self._renderer.frame(self._positions, self._targets, self.scenario.name)
        if self.render_mode == "human":
            self._renderer.show(frame, self.metadata["render_fps"])
            return None
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
