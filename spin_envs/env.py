"""``SwarmEnv``: the PettingZoo parallel env of every scenario, a view of a one-copy world.

The physics, the targets, the observations and the rewards live in
:class:`spin_envs.world.BatchedWorld`; this class adds PettingZoo's per-agent dicts, the
spaces and rendering. ``reset_arrays`` / ``step_arrays`` are the stacked-array fast path.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from spin_envs.config import FaultConfig, WorldConfig, did_you_mean
from spin_envs.scenarios.base import FloatArray, Scenario
from spin_envs.world import BatchedWorld


def build_config(config_cls: type[WorldConfig], config: WorldConfig | None, overrides: dict[str, Any]) -> WorldConfig:
    """Apply keyword overrides to a scenario config; an unknown key is an error."""
    base = config if config is not None else config_cls()
    if not isinstance(base, config_cls):
        raise TypeError(f"config must be a {config_cls.__name__}, got {type(base).__name__}")
    names = config_cls.field_names()
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        # Python's own wording as well: wrappers (TorchRL's GymEnv probing with frameskip=) read
        # "unexpected keyword argument 'name'" to learn that the env does not take an argument.
        unexpected = " and ".join(f"an unexpected keyword argument {key!r}" for key in unknown)
        raise TypeError(
            f"unknown option(s) {unknown} for {config_cls.__name__}: {config_cls.__name__}.__init__() got "
            f"{unexpected}; valid options: {names} and the fault options {FaultConfig.field_names()}."
            + "".join(did_you_mean(key, [*names, *FaultConfig.field_names()]) for key in unknown)
        )
    return dataclasses.replace(base, **overrides) if overrides else base


def split_faults(faults: FaultConfig | None, options: dict[str, Any]) -> tuple[FaultConfig, dict[str, Any]]:
    """Take the fault levels (``attrition_rate=`` …) out of keyword options.

    Args:
        faults: Levels to start from (``None``: every fault off).
        options: Keyword options; those named like a :class:`FaultConfig` field replace its levels.

    Returns:
        ``(the validated fault levels, the other options)``.
    """
    names = FaultConfig.field_names()
    levels = {k: v for k, v in options.items() if k in names}
    start = faults if faults is not None else FaultConfig()
    if not isinstance(start, FaultConfig):
        raise TypeError(f"faults must be a FaultConfig, got {type(start).__name__}")
    return dataclasses.replace(start, **levels), {k: v for k, v in options.items() if k not in names}


class SwarmEnv(ParallelEnv):  # type: ignore[misc]  # pettingzoo ships no type information
    """A swarm of ``N`` point agents in ``[0, L]²`` (see docs/envs.md); one subclass per scenario.

    Args:
        config: A scenario config; ``None`` takes the paper's defaults.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        faults: Fault levels (``None``: no fault). Under attrition a failed agent terminates
            (``terminations[a] = True``) and leaves :attr:`agents`; its body stays in the arena.
        **overrides: Config fields to replace (``n_agents=25``, ``reward_mode="zero"``…) and
            fault levels (``attrition_rate=0.3``…, fields of :class:`~spin_envs.config.FaultConfig`).
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array", "human"],
        "render_fps": 15,
        "name": "swarm_v0",
        "is_parallelizable": True,
    }
    scenario: Scenario[Any]

    def __init__(
        self,
        config: WorldConfig | None = None,
        render_mode: str | None = None,
        faults: FaultConfig | None = None,
        **overrides: Any,
    ) -> None:
        faults, overrides = split_faults(faults, overrides)
        self.config = build_config(self.scenario.config_cls, config, overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is invalid: expected None or one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        cfg = self.config
        self.world = BatchedWorld(self.scenario, cfg, 1, faults=faults)
        self.possible_agents = [f"agent_{i}" for i in range(cfg.n_agents)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.n_targets = self.world.n_targets
        self.obs_dim = self.world.obs_dim
        self.layout = self.world.layout
        self._obs_space = spaces.Box(self.world.obs_low, self.world.obs_high, dtype=np.float32)
        self._act_space = spaces.Box(0.0, 1.0, (5,), np.float32)
        bound = 2.0 * cfg.arena_size
        self.state_space = spaces.Box(-bound, bound, (4 * cfg.n_agents + 2 * self.n_targets + 1,), np.float32)
        self._renderer: Any = None
        self._live: frozenset[str] = frozenset()
        # One empty info dict shared by every agent: nothing writes into it.
        self._empty_info: dict[str, Any] = {}
        # The step's constant dicts, copied rather than rebuilt: a copy of a dict skips the
        # hashing and insertion of N keys, which dominates a step of a large swarm.
        every = self.possible_agents
        self._flag_dicts = {flag: dict.fromkeys(every, flag) for flag in (False, True)}
        self._info_dict = dict.fromkeys(every, self._empty_info)
        self._fives = [5] * cfg.n_agents  # every action's length, compared in one go

    # ----------------------------------------------------------------- spaces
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
        return self.world.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"max_cycles={value!r} is invalid: expected an integer >= 1")
        self.world.max_cycles = int(value)

    @property
    def np_random(self) -> np.random.Generator:
        """The generator that drives resets."""
        return self.world.rng(0)

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self.world.rngs[0] = value

    @property
    def _needs_reset(self) -> bool:
        return bool(self.world.needs_reset[0])

    # ----------------------------------------------------------- ground truth
    @property
    def positions(self) -> FloatArray:
        """True positions ``(N, 2)`` (a copy)."""
        result: FloatArray = self.world.positions[0].copy()
        return result

    @property
    def velocities(self) -> FloatArray:
        """True velocities ``(N, 2)`` (a copy)."""
        result: FloatArray = self.world.velocities[0].copy()
        return result

    @property
    def targets(self) -> FloatArray:
        """True targets ``(M, 2)`` at the current step (a copy)."""
        result: FloatArray = self.world.targets[0].copy()
        return result

    @property
    def timestep(self) -> int:
        """Steps taken since the last reset."""
        return int(self.world.t[0])

    @property
    def scenario_name(self) -> str:
        """The scenario's short name (``scenario.name``)."""
        return self.scenario.name

    def task_metric(self) -> float:
        """Primary task metric of the current true state (see ``scenario.metric``), over the
        surviving agents under attrition (NaN once every agent has failed)."""
        return float(self.world.task_metric()[0])

    @property
    def alive(self) -> NDArray[np.bool_]:
        """``(N,)`` True for the agents that have not failed (indexed like :attr:`possible_agents`)."""
        alive: NDArray[np.bool_] = self.world.alive[0]
        return alive

    def failed_fraction(self) -> float:
        """Fraction of the swarm that has failed so far (0 without attrition)."""
        return float(self.world.failed_fraction()[0])

    def state(self) -> NDArray[np.float32]:
        """Global state: positions (2N), velocities (2N), targets (2M), ``t / max_cycles``."""
        result: NDArray[np.float32] = self.world.state()[0]
        return result

    # ------------------------------------------------------------------ reset
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict[str, Any]]]:
        """Start an episode; see :meth:`reset_arrays` for ``options``.

        Returns:
            ``(observations, infos)``, dicts keyed by agent.
        """
        obs = self.reset_arrays(seed=seed, options=options)
        self.agents = self.possible_agents[:]
        self._live = frozenset(self.agents)
        return self._obs_dict(obs), self._info_dict.copy()

    def reset_arrays(self, seed: int | None = None, options: dict[str, Any] | None = None) -> NDArray[np.float32]:
        """Start an episode and return the stacked observations ``(N, obs_dim)``.

        Args:
            seed: Reseeds the env's generator.
            options: Optional ``{"positions": (N, 2), "velocities": (N, 2), "targets": (M, 2),
                "target_path": (max_cycles + 1, M, 2)}`` to start from a given state (each
                optional; missing parts are sampled); see
                :func:`spin_envs.validation.check_reset_options`. For Tracking, ``targets``
                fixes the target at ``t = 0`` and the path keeps its sampled amplitudes and
                phase; ``target_path`` replays a recorded target path. Unknown keys are
                ignored with a ``UserWarning``.
        """
        result: NDArray[np.float32] = self.world.reset(np.zeros(1, np.int64), [seed], [options])[0]
        return result

    # ------------------------------------------------------------------- step
    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, NDArray[np.float32]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Advance every agent one step.

        Args:
            actions: ``{agent: (5,) array}`` for every live agent, in ``[0, 1]``; actions of
                agents that have failed (attrition) may be given and are ignored, as TorchRL's
                ``PettingZooWrapper`` sends one for every possible agent.

        Returns:
            ``(observations, rewards, terminations, truncations, infos)`` dicts.
        """
        if self.agents and len(self.agents) < self.config.n_agents and isinstance(actions, dict):
            actions = {a: v for a, v in actions.items() if a in self._live or a not in self._index}
        batch = self._actions_to_array(actions)
        if len(self.agents) < self.config.n_agents:
            # Failed agents send no action: theirs are ignored by the world anyway.
            full = np.zeros((self.config.n_agents, 5))
            full[[self._index[a] for a in self.agents]] = batch
            batch = full
        obs, reward, truncated = self.step_arrays(batch)
        if self.world.fault_state is not None and self.world.fault_state.attrition:
            return self._step_dicts(obs, reward, truncated)
        rewards = dict.fromkeys(self._info_dict, reward)
        terminations = self._flag_dicts[False].copy()
        truncations = self._flag_dicts[truncated].copy()
        observations = self._obs_dict(obs)
        infos = self._info_dict.copy()
        if truncated:
            self.agents = []
            self._live = frozenset()
        return observations, rewards, terminations, truncations, infos

    def _step_dicts(
        self, obs: NDArray[np.float32], reward: float, truncated: bool
    ) -> tuple[
        dict[str, NDArray[np.float32]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """The step's dicts under attrition: keyed by the agents live before the step; those
        that failed in it are terminated and leave :attr:`agents`."""
        before = self.agents
        alive = self.world.alive[0]
        observations = {a: obs[self._index[a]] for a in before}
        terminations = {a: not alive[self._index[a]] for a in before}
        self.agents = [] if truncated else [a for a in before if not terminations[a]]
        self._live = frozenset(self.agents)
        rewards = dict.fromkeys(before, reward)
        truncations = dict.fromkeys(before, truncated)
        return observations, rewards, terminations, truncations, dict.fromkeys(before, self._empty_info)

    def step_arrays(self, actions: NDArray[np.floating]) -> tuple[NDArray[np.float32], float, bool]:
        """Batched step on stacked arrays (the fast path used by trainers).

        Args:
            actions: ``(N, 5)`` actions, order ``[hold, left, right, down, up]``.

        Returns:
            ``(observations (N, obs_dim), team_reward, truncated)``; ``truncated`` is a Python bool.
        """
        if self.world.needs_reset[0]:
            raise RuntimeError(
                "step() called before reset() or after the episode ended (truncated, or every agent failed); "
                "call reset() first"
            )
        obs, reward, truncated = self.world.step(actions, batched=False)
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(truncated[0])

    def _actions_to_array(self, actions: dict[str, Any]) -> NDArray[np.float64]:
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        if self._needs_reset:
            raise RuntimeError(
                "step() called before reset() or after the episode ended (truncated, or every agent failed); "
                "call reset() first"
            )
        # Most callers build the dict from ``env.agents``: same keys, same order, same string
        # objects, so one list comparison (identity first) replaces the set comparison and
        # the N lookups.
        in_order = list(actions) == self.agents
        if not in_order and (len(actions) != len(self.agents) or actions.keys() != self._live):
            missing = sorted(set(self.agents) - actions.keys(), key=self._sort_key)
            extra = sorted(map(str, actions.keys() - set(self.agents)))
            raise ValueError(f"actions keys do not match the live agents: missing {missing[:10]}, unknown {extra[:10]}")
        rows = list(actions.values()) if in_order else [actions[a] for a in self.agents]
        batch = self._joined(rows)
        if batch is None:
            try:
                batch = np.array(rows, dtype=np.float64)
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

    def _joined(self, rows: list[Any]) -> NDArray[Any] | None:
        """The rows as one ``(N, 5)`` real array if each is 5 real numbers in one dimension, else None.

        Joining the rows end to end and checking their lengths is faster than converting the
        list of rows as a whole (which sets up a cast for each row). Anything else (scalars,
        ragged or nested rows, strings, complex numbers) is left to the checks that name the agent.
        """
        try:
            flat = np.concatenate(rows)
            lengths = list(map(len, rows))
        except (ValueError, TypeError):
            return None
        if flat.ndim != 1 or flat.dtype.kind not in "biuf" or lengths != self._fives:
            return None
        return flat.reshape(-1, 5)

    def _sort_key(self, agent: str) -> int:
        return self._index.get(agent, -1)

    def _obs_dict(self, obs: NDArray[np.float32]) -> dict[str, NDArray[np.float32]]:
        # Rows of one array: views, no copies (``list`` makes them faster than ``zip`` iterating the array).
        return dict(zip(self.possible_agents, list(obs), strict=True))

    # ----------------------------------------------------------------- render
    def render(self, mode: str | None = None) -> NDArray[np.uint8] | None:
        """``rgb_array``: an ``(H, W, 3)`` uint8 frame; ``human``: a pygame window.

        Args:
            mode: ``None`` renders in the env's ``render_mode``; a mode from
                ``metadata["render_modes"]`` renders this call in that mode (the older
                PettingZoo signature, which RLlib's ``ParallelPettingZooEnv.render`` still calls).
        """
        if mode is not None and mode not in self.metadata["render_modes"]:
            raise ValueError(f"mode={mode!r} is invalid: expected None or one of {self.metadata['render_modes']}")
        mode = mode or self.render_mode
        if mode is None:
            return None
        from spin_envs.render import Renderer

        if self._renderer is None:
            cfg = self.config
            self._renderer = Renderer(cfg.arena_size, cfg.body_radius, cfg.sense_radius, k_max=cfg.k_max)
        frame = self._renderer.frame(self.world.positions[0], self.world.targets[0], self.scenario)
        if mode == "human":
            self._renderer.show(frame, self.metadata["render_fps"])
            return None
        result: NDArray[np.uint8] | None = frame
        return result

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
