"""``BatchedWorld``: ``E`` copies of one scenario, stepped together in one array step.

This is the one implementation of the swarm world. The PettingZoo env is a view of a world
with ``E = 1``; the Gymnasium vector env and the TorchRL env are views of a world with ``E``
copies. Copy ``e`` owns its generator (seeded as the single env would be), its task, its
clock and its stress streams, so it plays exactly the episode a single env reset with the
same seed plays, whatever the other copies do.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Concatenate, ParamSpec, TypeVar

import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray

from spin_envs import contacts, core, kernels
from spin_envs.config import FaultConfig, WorldConfig
from spin_envs.faults import FaultState
from spin_envs.scenarios.base import FloatArray, Scenario, stack_tasks, survivor_mean
from spin_envs.validation import RESET_KEYS, check_actions, check_reset_options

#: ``reset`` option keys a world understands.
RESET_OPTIONS = RESET_KEYS


@dataclass(frozen=True)
class Stress:
    """One observation-stress layer, applied after the world computes the observations.

    Attributes:
        kind: ``"noise"`` (Gaussian, standard deviation ``level``) or ``"dropout"``
            (each coordinate entry set to 0 with probability ``level``).
        level: The standard deviation or the drop probability.
    """

    kind: str
    level: float

    @property
    def spawn_key(self) -> int:
        """Key that separates this layer's stream from the env's generator and other layers."""
        return 1 if self.kind == "noise" else 2

    def stream_key(self, seed: int | None) -> np.uint64:
        """The layer's stream key for a reset with ``seed`` (``None``: fresh OS entropy)."""
        sequence = np.random.SeedSequence(seed, spawn_key=(self.spawn_key,))
        key: np.uint64 = sequence.generate_state(1, np.uint64)[0]
        return key


P = ParamSpec("P")
R = TypeVar("R")


def _on_threads(method: Callable[Concatenate[BatchedWorld, P], R]) -> Callable[Concatenate[BatchedWorld, P], R]:
    """Run ``method`` with the kernels on the world's threads (:func:`spin_envs.kernels.using_threads`)."""

    def run(self: BatchedWorld, /, *args: P.args, **kwargs: P.kwargs) -> R:
        if self.threads == 1:
            return method(self, *args, **kwargs)
        with kernels.using_threads(self.threads):
            return method(self, *args, **kwargs)

    functools.update_wrapper(run, method)
    return run


class BatchedWorld:
    """``E`` independent copies of one scenario.

    Args:
        scenario: The scenario object.
        config: Its config.
        num_envs: Number of copies ``E``.
        stress: Observation-stress layers, applied in order.
        threads: Threads of the compiled kernels, each stepping a contiguous chunk of the
            copies; results are the same bit for bit for any number. ``None`` (auto): every
            thread numba may use (``NUMBA_NUM_THREADS``, by default the machine's cores) from
            :data:`~spin_envs.kernels.parallel.AUTO_MIN_AGENT_COPIES` agent-copies ``E × N``
            on, else one; never more than ``E``.
        faults: Fault levels (:class:`~spin_envs.config.FaultConfig`; ``None``: no fault).

    Attributes:
        positions: ``(E, N, 2)`` true positions.
        velocities: ``(E, N, 2)`` true velocities.
        targets: ``(E, M, 2)`` true targets at each copy's current step.
        t: ``(E,)`` steps since each copy's reset.
        obs: ``(E, N, obs_dim)`` float32, the latest observations (stress applied); a new
            array after every reset and step, so earlier ones stay as they were.
        needs_reset: ``(E,)`` True for copies that were never reset or are truncated.
        terminated: ``(E,)`` True for copies whose agents have all failed (attrition).
        faults: The fault levels; ``fault_state`` their per-copy draws (``None`` without faults).
        task_reward: ``(E,)`` the scenario's team reward of the last step, before the safety penalties.
        penalties: ``(E, N)`` each agent's safety penalty in the last step
            (:func:`spin_envs.contacts.safety_penalties`; 0 for a failed agent); the team reward is
            :attr:`task_reward` less their mean over the surviving agents. ``None`` when
            ``overlap_penalty`` and ``wall_penalty`` are both 0.

    Observations under attrition keep their shape: the row of a failed agent is all zeros
    (it observes nothing), while its body is still seen by its peers; :attr:`alive` says
    which rows are live.
    """

    def __init__(
        self,
        scenario: Scenario[Any],
        config: WorldConfig,
        num_envs: int = 1,
        stress: Sequence[Stress] = (),
        threads: int | None = None,
        faults: FaultConfig | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} is invalid: expected an integer >= 1")
        self.scenario, self.config, self.num_envs = scenario, config, int(num_envs)
        e, n = self.num_envs, config.n_agents
        self.threads = kernels.resolve_threads(threads, e, n)
        self.n_targets = scenario.n_targets(config)
        self.obs_dim = core.obs_dim(self.n_targets, config.k_max)
        self.layout = core.observation_layout(self.n_targets, config.k_max)
        self.max_cycles = config.max_cycles
        self.positions = np.zeros((e, n, 2))
        self.velocities = np.zeros((e, n, 2))
        self.targets = np.zeros((e, self.n_targets, 2))
        self.t = np.zeros(e, np.int64)
        self.obs = np.zeros((e, n, self.obs_dim), np.float32)
        self.needs_reset = np.ones(e, bool)
        self.terminated: NDArray[np.bool_] = np.zeros(e, bool)
        self.task_reward: FloatArray = np.zeros(e)
        self.penalties: FloatArray | None = None
        self.rngs: list[np.random.Generator | None] = [None] * e
        self.task: dict[str, NDArray[Any]] | None = None
        self._path: FloatArray | None = None  # (E, T + 1, M, 2) recorded target paths
        self._has_path = np.zeros(e, bool)
        self.stress = tuple(stress)
        self._keys = np.zeros((len(self.stress), e), np.uint64)
        self._counters = np.zeros(e, np.uint64)
        self._keyed = np.zeros(e, bool)  # copies whose streams have a key
        self.faults = faults if faults is not None else FaultConfig()
        self.fault_state = FaultState(self.faults, config, e) if self.faults.active else None
        self._counted = bool(self.stress) or self.fault_state is not None
        bound = 2.0 * config.arena_size
        self.obs_low = np.full(self.obs_dim, -bound, np.float32)
        self.obs_high = np.full(self.obs_dim, bound, np.float32)
        self.obs_low[self.layout["peer_mask"]], self.obs_high[self.layout["peer_mask"]] = 0.0, 1.0

    # ------------------------------------------------------------------ reset
    def rng(self, copy: int) -> np.random.Generator:
        """Copy ``copy``'s generator (created from OS entropy on first use)."""
        got = self.rngs[copy]
        if got is None:
            got, _ = seeding.np_random()
            self.rngs[copy] = got
        return got

    @_on_threads
    def reset(
        self,
        copies: Sequence[int] | NDArray[np.integer] | None = None,
        seeds: Sequence[int | None] | None = None,
        options: Sequence[dict[str, Any] | None] | None = None,
    ) -> NDArray[np.float32]:
        """Start a new episode in the given copies and compute their observations.

        Args:
            copies: Indices of the copies to reset (all by default).
            seeds: One seed per reset copy (``None`` entries continue that copy's streams).
            options: One ``reset`` options dict per reset copy (keys in :data:`RESET_OPTIONS`).

        Returns:
            :attr:`obs` (all copies; the reset ones hold their first observation).
        """
        idx = np.arange(self.num_envs) if copies is None else np.asarray(copies, dtype=np.int64).reshape(-1)
        if len(idx) == 0:
            return self.obs
        seeds = [None] * len(idx) if seeds is None else list(seeds)
        options = [None] * len(idx) if options is None else list(options)
        cfg = self.config
        for copy, seed, opts in zip(idx.tolist(), seeds, options, strict=True):
            self._reset_copy(copy, seed, opts, cfg)
        self._draw_faults(idx)
        self._observe(idx, idx)
        return self.obs

    def seed_streams(self, copy: int, seed: int | None) -> None:
        """Key copy ``copy``'s stress and fault streams from ``seed`` without touching its generator."""
        for layer, stress in enumerate(self.stress):
            self._keys[layer, copy] = stress.stream_key(seed)
        if self.fault_state is not None:
            self.fault_state.rekey(copy, seed)
        self._counters[copy] = 0
        self._keyed[copy] = True

    def _draw_faults(self, copies: NDArray[np.int64]) -> None:
        if self.fault_state is not None and len(copies):
            self.fault_state.draw(copies, self._counters[copies], self.max_cycles)

    def _reset_copy(self, copy: int, seed: int | None, opts: dict[str, Any] | None, cfg: WorldConfig) -> None:
        if seed is not None:
            self.rngs[copy], _ = seeding.np_random(seed)
        rng = self.rng(copy)
        if seed is not None or not self._keyed[copy]:
            self.seed_streams(copy, seed)
        given = check_reset_options(opts, cfg, self.n_targets, self.max_cycles)
        self.positions[copy] = core.sample_start(rng, cfg)
        task = self.scenario.sample_task(rng, cfg)
        self.velocities[copy] = 0.0
        if "positions" in given:
            self.positions[copy] = given["positions"]
        if "velocities" in given:
            self.velocities[copy] = given["velocities"]
        if "targets" in given:
            task = self.scenario.task_from_targets(given["targets"], task, cfg)
        if self.task is None:
            self.task = {k: np.repeat(v, self.num_envs, axis=0) for k, v in stack_tasks([task]).items()}
        for key, value in task.items():
            self.task[key][copy] = value
        self._has_path[copy] = "target_path" in given
        if "target_path" in given:
            path = given["target_path"]
            if self._path is None or self._path.shape[1] < len(path):
                grown = np.zeros((self.num_envs, len(path), self.n_targets, 2))
                if self._path is not None:
                    grown[:, : self._path.shape[1]] = self._path
                self._path = grown
            self._path[copy, : len(path)] = path
            self._path[copy, len(path) :] = path[-1]
        self.t[copy] = 0
        self.needs_reset[copy] = False
        self.terminated[copy] = False
        self.targets[copy] = self._targets_at(np.array([copy]))[0]

    # ------------------------------------------------------------------- step
    @_on_threads
    def step(
        self, actions: NDArray[Any], reset: NDArray[np.bool_] | None = None, batched: bool = True
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_]]:
        """Advance every copy one step.

        Args:
            actions: ``(E, N, 5)`` actions in ``[0, 1]`` (validated: see
                :func:`spin_envs.validation.check_actions`).
            reset: Optional ``(E,)`` mask of copies to reset instead of stepping (Gymnasium's
                next-step autoreset): their actions are ignored, their reward is 0 and they
                are not truncated.
            batched: False for a single env's ``(N, 5)`` actions (errors then name no copy).

        Returns:
            ``(obs (E, N, obs_dim) float32, team_reward (E,) float64, truncated (E,) bool)``.
        """
        cfg = self.config
        stepping = ~reset if reset is not None else None
        pending = self.needs_reset if stepping is None else self.needs_reset & stepping
        if pending.any():
            raise RuntimeError(
                f"step() called on copy {int(np.argmax(pending))} before reset() or after it was truncated; "
                "call reset() first"
            )
        a = check_actions(actions, self.num_envs, cfg.n_agents, cfg.strict_actions, batched)
        if self.fault_state is not None:
            a = self.fault_state.hold(a, self.velocities, self.t)
        core.step_world(self.positions, self.velocities, a, cfg)
        self.t += 1
        self.targets[:] = self._targets_at(None)
        reset_idx = np.flatnonzero(reset) if reset is not None else np.empty(0, np.int64)
        for copy in reset_idx.tolist():
            self._reset_copy(copy, None, None, cfg)
        self._draw_faults(reset_idx)
        self._observe(None, reset_idx)
        alive = self.alive if self.fault_state is not None and self.fault_state.attrition else None
        if cfg.reward_mode == "zero":
            reward = np.zeros(self.num_envs)
        elif alive is not None:
            reward = self.scenario.survivor_reward(self.positions, self.targets, alive, cfg)
        else:
            reward = np.asarray(self.scenario.reward(self.positions, self.targets, cfg), dtype=np.float64)
        self.task_reward, self.penalties = reward, None
        # Without weights nothing is computed, so the reward stays the scenario's bit for bit.
        if contacts.penalties_on(cfg):
            self.penalties = contacts.safety_penalties(self.positions, cfg)
            if alive is not None:  # a failed agent pays nothing; its body still counts for its peers
                self.penalties[~alive] = 0.0
                reward = reward - survivor_mean(self.penalties, alive, empty=0.0)
            else:
                reward = reward - self.penalties.mean(axis=1)
        truncated = self.t >= self.max_cycles
        if alive is not None:
            self.terminated = np.logical_not(alive.any(axis=1))
        if len(reset_idx):
            reward[reset_idx] = 0.0
            self.task_reward[reset_idx] = 0.0
            if self.penalties is not None:
                self.penalties[reset_idx] = 0.0
            truncated[reset_idx] = False
        self.needs_reset |= truncated | self.terminated
        return self.obs, reward, truncated

    def _targets_at(self, copies: NDArray[np.int64] | None) -> FloatArray:
        assert self.task is not None
        task = self.task if copies is None else {k: v[copies] for k, v in self.task.items()}
        t = self.t if copies is None else self.t[copies]
        targets = np.asarray(self.scenario.targets_at(task, t, self.config), dtype=np.float64)
        has_path = self._has_path if copies is None else self._has_path[copies]
        if self._path is not None and has_path.any():
            rows = np.flatnonzero(has_path)
            chosen = np.arange(self.num_envs)[rows] if copies is None else copies[rows]
            step = np.minimum(t[rows], self._path.shape[1] - 1)
            targets = targets.copy()
            targets[rows] = self._path[chosen, step]
        return targets

    def _observe(self, copies: NDArray[np.int64] | None, fresh: NDArray[np.int64]) -> None:
        # A fresh array each time: observations handed out earlier (PettingZoo dicts hold
        # row views) must not change under the caller's feet. ``fresh``: the copies whose
        # observation is a reset observation (a delay never holds those back).
        # Order: true observation (byzantine shifts inside), lost links, delay, stress
        # layers, failed rows zeroed; the PettingZoo stress wrappers sit on top in the same order.
        cfg, faults = self.config, self.fault_state
        whole = copies is None or (len(copies) == self.num_envs and bool((copies == np.arange(self.num_envs)).all()))
        # ``sel``: the copies observed, ``None`` for all of them in order (no gathered copies).
        sel = None if whole else copies
        if sel is None:
            shift = None if faults is None else faults.shift_of(None)
            obs = core.observe(self.positions, self.velocities, self.targets, cfg, shift=shift)
            counters, t = self._counters, self.t
        else:
            shift = None if faults is None else faults.shift_of(sel)
            pos, vel, tgt = self.positions[sel], self.velocities[sel], self.targets[sel]
            obs = core.observe(pos, vel, tgt, cfg, shift=shift)
            counters, t = self._counters[sel], self.t[sel]
        if faults is not None:
            obs = faults.observe(obs, sel, counters, self.layout, fresh)
        for layer, stress in enumerate(self.stress):
            keys = self._keys[layer] if sel is None else self._keys[layer, sel]
            apply_stress(obs, stress, keys, counters, self.layout, self.obs_low, self.obs_high)
        if faults is not None:
            faults.zero_failed(obs, sel, t)
        if self._counted:
            if sel is None:
                self._counters = counters + np.uint64(1)
            else:
                self._counters[sel] = counters + np.uint64(1)
        if sel is None:
            self.obs = obs
        else:
            self.obs = self.obs.copy()
            self.obs[sel] = obs

    # ------------------------------------------------------------ evaluation
    @property
    def alive(self) -> NDArray[np.bool_]:
        """``(E, N)`` True for the agents that have not failed (all of them without attrition)."""
        if self.fault_state is None:
            return np.ones(self.positions.shape[:2], bool)
        return self.fault_state.alive(self.t)

    def failed_fraction(self) -> FloatArray:
        """``(E,)`` fraction of each copy's agents that have failed so far."""
        fraction: FloatArray = np.logical_not(self.alive).mean(axis=1)
        return fraction

    @_on_threads
    def task_metric(self) -> FloatArray:
        """``(E,)`` primary task metric of each copy's true state, over its surviving agents (NaN if none is left)."""
        if self.fault_state is not None and self.fault_state.attrition:
            return self.scenario.survivor_metric(self.positions, self.targets, self.alive, self.config)
        return np.asarray(self.scenario.task_metric(self.positions, self.targets, self.config), dtype=np.float64)

    def state(self) -> NDArray[np.float32]:
        """``(E, 4N + 2M + 1)`` global state: positions, velocities, targets, ``t / max_cycles``."""
        e = self.num_envs
        return np.concatenate(
            [
                self.positions.reshape(e, -1),
                self.velocities.reshape(e, -1),
                self.targets.reshape(e, -1),
                (self.t / self.max_cycles)[:, None],
            ],
            axis=1,
        ).astype(np.float32)


def apply_stress(
    obs: NDArray[np.float32],
    stress: Stress,
    keys: NDArray[np.uint64],
    counters: NDArray[np.uint64],
    layout: dict[str, slice],
    low: NDArray[np.float32],
    high: NDArray[np.float32],
) -> None:
    """Apply one stress layer to ``obs`` ``(E, N, D)`` in place (see :func:`spin_envs.kernels.stress_observations`)."""
    kernels.stress_observations(
        obs,
        np.ascontiguousarray(keys, dtype=np.uint64),
        np.ascontiguousarray(counters, dtype=np.uint64),
        0 if stress.kind == "noise" else 1,
        float(stress.level),
        layout["peers"].start,
        layout["peer_mask"].start,
        low,
        high,
    )
