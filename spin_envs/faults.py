"""Faults of a batched world: agents that fail, stall, lie, lag and lose links.

:class:`FaultState` holds what the faults of :class:`~spin_envs.config.FaultConfig` have
drawn for each copy of a :class:`~spin_envs.world.BatchedWorld` and applies them inside the
world's step, in compiled kernels over every copy (:mod:`spin_envs.kernels.faults`):

* before the dynamics, the actions of failed and stuck agents are zeroed and failed agents
  are stopped (``hold``);
* the observation kernel adds each byzantine agent's displacement to the position its
  peers see (``shift``);
* after it, peer slots are lost (``lose_links``), the observation is delayed (``delay``)
  and, after the stress layers, the rows of failed agents are zeroed (``zero_failed``).

Each fault draws from its own stream, keyed from the reset seed with its own spawn key
(after the stress layers' 1 and 2) and counted per observation like the stress layers, so a
copy's draws depend only on its seed and on which observation of its stream this is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from spin_envs import kernels
from spin_envs.config import FaultConfig, WorldConfig

#: A byzantine agent's reported position is displaced by this fraction of ``sense_radius``
#: (7.5 at the paper's 15): about two body diameters, large enough to mislead a neighbour
#: and small enough to stay a plausible reading.
BYZANTINE_SHIFT = 0.5

#: Spawn keys of the fault streams (the stress layers use 1 and 2).
SPAWN_KEYS = {"attrition_rate": 3, "stuck_rate": 4, "byzantine_rate": 5, "link_loss": 6}


def stream_key(spawn_key: int, seed: int | None) -> np.uint64:
    """A stream key for a reset with ``seed`` (``None``: fresh OS entropy)."""
    key: np.uint64 = np.random.SeedSequence(seed, spawn_key=(spawn_key,)).generate_state(1, np.uint64)[0]
    return key


class FaultState:
    """The per-copy draws of the faults of ``E`` copies and their effects.

    Args:
        faults: The fault levels (at least one above 0).
        config: The world's config.
        num_envs: Number of copies ``E``.

    Attributes:
        failed_at: ``(E, N)`` int64, the step at which each agent fails (``kernels.NEVER``: never).
        stuck_at: ``(E, N)`` int64, the step from which its actuators are stalled.
        shift: ``(E, N, 2)`` float64, the displacement of the position it reports to its peers.
    """

    def __init__(self, faults: FaultConfig, config: WorldConfig, num_envs: int) -> None:
        faults.check_horizon(config.max_cycles)
        self.faults, self.config = faults, config
        e, n = num_envs, config.n_agents
        self.failed_at = np.full((e, n), kernels.NEVER, np.int64)
        self.stuck_at = np.full((e, n), kernels.NEVER, np.int64)
        self.shift = np.zeros((e, n, 2))
        self.keys = np.zeros((len(SPAWN_KEYS), e), np.uint64)
        self._history: list[NDArray[np.float32]] | None = None  # obs_delay observations, oldest at _head
        self._head = 0

    @property
    def attrition(self) -> bool:
        """True if agents may fail."""
        return self.faults.attrition_rate > 0

    def rekey(self, copy: int, seed: int | None) -> None:
        """Key copy ``copy``'s fault streams from ``seed``."""
        for row, spawn in enumerate(SPAWN_KEYS.values()):
            self.keys[row, copy] = stream_key(spawn, seed)

    def draw(self, copies: NDArray[np.int64], counters: NDArray[np.uint64], horizon: int) -> None:
        """Draw the episode's failures, stalls and displacements of the reset copies.

        Args:
            copies: ``(C,)`` indices of the reset copies.
            counters: ``(C,)`` their observation counters at the reset observation.
            horizon: The episode length the onsets are spread over.
        """
        f, n, c = self.faults, self.config.n_agents, len(copies)
        counters = np.ascontiguousarray(counters, np.uint64)
        for row, (name, target) in enumerate((("attrition_rate", self.failed_at), ("stuck_rate", self.stuck_at))):
            rate = getattr(f, name)
            if rate > 0:
                out = np.empty((c, n), np.int64)
                kernels.draw_onsets(np.ascontiguousarray(self.keys[row, copies]), counters, rate, horizon, out)
                target[copies] = out
        if f.byzantine_rate > 0:
            out3 = np.empty((c, n, 2))
            size = BYZANTINE_SHIFT * self.config.sense_radius
            kernels.draw_shifts(np.ascontiguousarray(self.keys[2, copies]), counters, f.byzantine_rate, size, out3)
            self.shift[copies] = out3

    def hold(
        self, actions: NDArray[np.float64], velocities: NDArray[np.float64], t: NDArray[np.int64]
    ) -> NDArray[np.float64]:
        """The actions of a step from ``t`` ``(E,)``, with failed and stuck agents' zeroed (a new array if changed).

        Failed agents' velocities are set to 0 in place, so that they stop where they are.
        """
        f = self.faults
        if f.attrition_rate == 0 and f.stuck_rate == 0:
            return actions
        held = actions.copy()  # never write into the caller's array
        kernels.hold_faulty(held, velocities, self.failed_at, self.stuck_at, t + 1)
        return held

    def alive(self, t: NDArray[np.int64], copies: NDArray[np.int64] | None = None) -> NDArray[np.bool_]:
        """``(C, N)`` True for the agents of ``copies`` (all by default) that have not failed by step ``t`` ``(C,)``."""
        failed_at = self.failed_at if copies is None else self.failed_at[copies]
        return failed_at > t[:, None]

    def shift_of(self, copies: NDArray[np.int64] | None) -> NDArray[np.float64] | None:
        """The displacements to pass to the observation kernel, or None when no agent lies."""
        if self.faults.byzantine_rate == 0:
            return None
        return self.shift if copies is None else self.shift[copies]

    def observe(
        self,
        obs: NDArray[np.float32],
        copies: NDArray[np.int64] | None,
        counters: NDArray[np.uint64],
        layout: dict[str, slice],
        fresh: NDArray[np.int64],
    ) -> NDArray[np.float32]:
        """Lose links and delay the observations ``obs`` ``(C, N, D)`` of ``copies``.

        Args:
            obs: The copies' new observations (changed in place by the link loss).
            copies: ``(C,)`` their indices (``None``: every copy, in order).
            counters: ``(C,)`` their observation counters.
            layout: The observation layout.
            fresh: Indices of the copies whose observation is a reset observation (never delayed).

        Returns:
            The observations to hand out, ``(C, N, D)``.
        """
        f = self.faults
        if f.link_loss > 0:
            keys = self.keys[3] if copies is None else np.ascontiguousarray(self.keys[3, copies])
            kernels.lose_links(obs, keys, counters, f.link_loss, layout["peers"].start, layout["peer_mask"].start)
        if f.obs_delay == 0:
            return obs
        rows = slice(None) if copies is None else copies
        if self._history is None:
            shape = (self.failed_at.shape[0], *obs.shape[1:])
            self._history = [np.zeros(shape, np.float32) for _ in range(f.obs_delay)]
        if len(fresh) == len(obs):
            # Reset observations only: the first obs_delay steps repeat them.
            for past in self._history:
                past[rows] = obs
            return obs
        # A step of every copy: hand out the oldest observation and keep the new one in its
        # place (each array is handed out once, so the stress layers may write into it).
        out = self._history[self._head]
        self._history[self._head] = obs
        self._head = (self._head + 1) % f.obs_delay
        if len(fresh):
            for past in self._history:
                past[fresh] = obs[fresh]
            out[fresh] = obs[fresh]
        return out

    def zero_failed(self, obs: NDArray[np.float32], copies: NDArray[np.int64] | None, t: NDArray[np.int64]) -> None:
        """Zero, in place, the observation rows of the agents of ``copies`` (``None``: all) failed by ``t`` ``(C,)``."""
        if self.attrition:
            failed_at = self.failed_at if copies is None else np.ascontiguousarray(self.failed_at[copies])
            kernels.zero_failed(obs, failed_at, np.ascontiguousarray(t))
