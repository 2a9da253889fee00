"""Frozen configuration dataclasses for the swarm world and its scenarios.

Every default is the paper's. A scenario config subclasses
:class:`WorldConfig` and adds its own target geometry; ``spin_envs.make`` applies
keyword overrides with :func:`dataclasses.replace`, so a misspelled key is an error.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Literal

RewardMode = Literal["shaped", "zero"]
ExclusionMode = Literal["sequential", "vectorized"]

# Random sequential adsorption of disks jams near an area fraction of 0.547; starts are
# drawn by rejection sampling, so we refuse configurations that come close to it.
MAX_START_PACKING = 0.40


#: One env of a configuration may need at most this much memory (arrays and the per-agent
#: objects of the dict API); an absurd ``n_agents`` is refused before anything is allocated.
MAX_ENV_BYTES = 8 * 2**30
#: Lattice points per axis of Coverage's Lloyd cost, at most (4096² points take 0.5 GiB).
MAX_LLOYD_LATTICE = 4096
#: Python objects per agent and step in the dict API (observation row, reward, flags, info dict).
_DICT_BYTES_PER_AGENT = 1024


def require(condition: bool, name: str, value: Any, allowed: str) -> None:
    """The one check of every config: raise ``ValueError("name=value is invalid: expected allowed")`` unless ``condition``.

    Args:
        condition: Whether ``value`` is allowed.
        name: The field, with its owner where that helps (``"ApfGains.pin"``).
        value: The value given.
        allowed: What is allowed, as the message's end (``"an integer >= 1"``).
    """
    if not condition:
        raise ValueError(f"{name}={value!r} is invalid: expected {allowed}")


def alternatives(values: Sequence[str]) -> str:
    """The allowed values for :func:`require`'s message: ``'a', 'b' or 'c'``."""
    quoted = [repr(v) for v in values]
    return quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"


def did_you_mean(value: str, known: Iterable[str]) -> str:
    """The end of an "unknown name" message: ``" Did you mean 'run'?"`` for the closest of ``known``, or ``""``.

    Args:
        value: The name given.
        known: The names allowed.

    Returns:
        A sentence with a leading space naming up to three close matches, or an empty string
        when none is close.
    """
    # Flags are compared without their dashes, which every one shares and which would make
    # '--outt' look as close to '--from' as to '--out'.
    bare = {name.lstrip("-"): name for name in known}
    close = difflib.get_close_matches(str(value).lstrip("-"), list(bare), n=3)
    return f" Did you mean {' or '.join(repr(bare[c]) for c in close)}?" if close else ""


def unknown_name(kind: str, value: str, known: Sequence[str]) -> str:
    """The message for a name that is not one of ``known``: what it is, the names allowed and the closest.

    Args:
        kind: What was named (``"subcommand"``, ``"option"``).
        value: The name given.
        known: The names allowed, in the order to list them.

    Returns:
        ``unknown subcommand 'rnu': expected one of run, stress, …. Did you mean 'run'?``
    """
    return f"unknown {kind} {value!r}: expected one of {', '.join(known)}." + did_you_mean(value, known)


def is_int(value: Any) -> bool:
    """Whether ``value`` is an integer (a bool is not)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """Whether ``value`` is a finite real number (a bool is not)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def _int_at_least(name: str, value: Any, low: int) -> None:
    require(is_int(value) and value >= low, name, value, f"an integer >= {low}")


def _number(name: str, value: Any, low: float | None = None, high: float | None = None, open_low: bool = False) -> None:
    """A finite real number in ``[low, high]`` (``(low, high]`` with ``open_low``); either bound optional."""
    inside = is_number(value)
    if inside and low is not None:
        inside = value > low if open_low else value >= low
    if inside and high is not None:
        inside = value <= high
    if low is not None and high is not None:
        allowed = f"a finite number in {'(' if open_low else '['}{low:g}, {high:g}]"
    elif low is not None:
        allowed = f"a finite number {'>' if open_low else '>='} {low:g}"
    else:
        allowed = "a finite number"
    require(inside, name, value, allowed)


def _ordered(low_name: str, low: float, high_name: str, high: float) -> None:
    require(low <= high, low_name, low, f"at most {high_name}={high!r}")


@dataclass(frozen=True)
class WorldConfig:
    """Physical world shared by all scenarios (the paper's defaults).

    Attributes:
        n_agents: Number of agents ``N``; agents are named ``agent_0 … agent_{N-1}``.
        arena_size: Side ``L`` of the square arena ``[0, L]²``; scenario coordinates
            scale by ``L / 100`` so that ``N`` can grow at a fixed density.
        max_cycles: Horizon ``T``; every agent is truncated after this many steps.
        body_radius: Body radius; two centres closer than ``2 * body_radius`` overlap.
        sense_radius: Sensing radius ``R_sense`` for the peer slots of observations.
        k_max: Neighbour cap: number of peer slots in an observation.
        velocity_retention: Factor on the previous velocity in ``v ← 0.72 v + 1.35 u``.
        accel_gain: Gain on the acceleration command ``u``.
        max_speed: Speed cap ``‖v‖ ≤ max_speed`` after the velocity update.
        wall_bounce: Velocity factor applied to the axis that hits a wall (elastic
            bounce-damping, negative reverses the component).
        push_velocity_factor: Velocity factor applied to both members of an
            overlapping pair each time they are pushed apart.
        exclusion_sweeps: Maximum number of body-exclusion sweeps per step.
        exclusion: ``"sequential"``: pairs pushed one at a time in index order, exactly
            as the paper's prototype (its recorded traces are reproduced step for step);
            ``"vectorized"``: all overlapping pairs of a sweep pushed at once (Jacobi),
            several times faster for very large swarms. Both keep the same invariants.
        start_margin: Start positions are uniform in ``[margin, L − margin]²``.
        reward_mode: ``"shaped"`` (dense team reward, see the scenario docs) or
            ``"zero"`` (the paper's all-zero rewards).
        strict_actions: Raise on finite actions outside ``[0, 1]`` instead of clipping.
        overlap_penalty: Weight of the shaped reward's overlap penalty: each agent pays this
            for every peer whose centre is closer than ``2 * body_radius − CONTACT_TOLERANCE``
            (the overlap of the safety metrics, :mod:`spin_envs.contacts`); the team reward
            loses the mean over agents. 0 (the default) leaves the reward as it was.
        wall_penalty: Weight of the shaped reward's wall penalty: each agent whose centre is
            closer than ``body_radius − CONTACT_TOLERANCE`` to a wall pays this; the team
            reward loses the mean over agents. 0 (the default) leaves the reward as it was.
        penalty_clearance: Extra radius the safety penalties give every body: a pair pays when
            its centres are closer than ``2 * (body_radius + penalty_clearance)``, a body when its
            centre is closer than ``body_radius + penalty_clearance`` to a wall (each less
            ``CONTACT_TOLERANCE``). The penalties then charge near contacts too, which teaches
            agents to stop short of touching; 0 (the default) charges exactly the contacts the
            safety metrics count. It changes nothing while both weights are 0.
    """

    n_agents: int = 10
    arena_size: float = 100.0
    max_cycles: int = 120
    body_radius: float = 2.0
    sense_radius: float = 15.0
    k_max: int = 8
    velocity_retention: float = 0.72
    accel_gain: float = 1.35
    max_speed: float = 2.6
    wall_bounce: float = -0.35
    push_velocity_factor: float = 0.6
    exclusion_sweeps: int = 3
    exclusion: ExclusionMode = "sequential"
    start_margin: float = 2.0
    reward_mode: RewardMode = "shaped"
    strict_actions: bool = False
    overlap_penalty: float = 0.0
    wall_penalty: float = 0.0
    penalty_clearance: float = 0.0

    #: Target points in an observation (at most), for the memory estimate.
    max_targets: ClassVar[int] = 9

    def __post_init__(self) -> None:
        _int_at_least("n_agents", self.n_agents, 1)
        _number("arena_size", self.arena_size, 0, open_low=True)
        _int_at_least("max_cycles", self.max_cycles, 1)
        _number("body_radius", self.body_radius, 0)
        _number("sense_radius", self.sense_radius, 0, open_low=True)
        _int_at_least("k_max", self.k_max, 0)
        _number("velocity_retention", self.velocity_retention, 0, 1)
        _number("accel_gain", self.accel_gain, 0)
        _number("max_speed", self.max_speed, 0, open_low=True)
        _number("wall_bounce", self.wall_bounce, -1, 0)
        _number("push_velocity_factor", self.push_velocity_factor, 0, 1)
        _int_at_least("exclusion_sweeps", self.exclusion_sweeps, 0)
        require(
            is_number(self.start_margin) and 0 <= self.start_margin < self.arena_size / 2,
            "start_margin",
            self.start_margin,
            f"a number in [0, arena_size/2 = {self.arena_size / 2})",
        )
        require(
            self.exclusion in ("sequential", "vectorized"), "exclusion", self.exclusion, "'sequential' or 'vectorized'"
        )
        require(self.reward_mode in ("shaped", "zero"), "reward_mode", self.reward_mode, "'shaped' or 'zero'")
        require(isinstance(self.strict_actions, bool), "strict_actions", self.strict_actions, "True or False")
        for name in ("overlap_penalty", "wall_penalty"):
            _number(name, getattr(self, name), 0)
            require(
                self.reward_mode == "shaped" or getattr(self, name) == 0,
                name,
                getattr(self, name),
                "0 with reward_mode='zero' (the all-zero rewards have no penalty terms)",
            )
        _number("penalty_clearance", self.penalty_clearance, 0)
        side = self.arena_size - 2 * self.start_margin
        fraction = self.n_agents * math.pi * self.body_radius**2 / side**2
        require(
            fraction <= MAX_START_PACKING,
            "n_agents",
            self.n_agents,
            f"at most {int(MAX_START_PACKING * side**2 / (math.pi * max(self.body_radius, 1e-9) ** 2))} agents "
            f"for arena_size={self.arena_size} and body_radius={self.body_radius} (start packing fraction "
            f"{fraction:.2f} > {MAX_START_PACKING}); raise arena_size to keep the density",
        )
        self._check_memory()

    def _bytes_per_agent(self) -> int:
        """Peak bytes per agent of a step: observations (kept, wrapped and stacked), state, neighbours, dicts."""
        obs_dim = 4 + 2 * self.max_targets + 3 * self.k_max
        return 3 * 4 * obs_dim + 16 * 8 + 2 * 8 * self.k_max + _DICT_BYTES_PER_AGENT

    def _fixed_bytes(self) -> int:
        """Bytes that do not grow with ``N`` (a scenario's own arrays)."""
        return 0

    def estimated_bytes(self) -> int:
        """A rough upper estimate of the memory one env of this config needs."""
        return int(self.n_agents) * self._bytes_per_agent() + self._fixed_bytes()

    def _check_memory(self) -> None:
        need = self.estimated_bytes()
        if need > MAX_ENV_BYTES:
            most = max((MAX_ENV_BYTES - self._fixed_bytes()) // self._bytes_per_agent(), 0)
            raise ValueError(
                f"n_agents={self.n_agents!r} is invalid: expected at most {most:,} agents with k_max={self.k_max}; "
                f"this config would need about {need / 2**30:.1f} GiB for one env (limit MAX_ENV_BYTES = "
                f"{MAX_ENV_BYTES / 2**30:.0f} GiB)"
            )

    @property
    def min_distance(self) -> float:
        """Minimum centre distance ``2 * body_radius``."""
        return 2.0 * self.body_radius

    @property
    def scale(self) -> float:
        """Factor ``L / 100`` applied to scenario coordinates."""
        return self.arena_size / 100.0

    @classmethod
    def field_names(cls) -> list[str]:
        """Names of all configurable fields, for error messages."""
        return [f.name for f in fields(cls)]


@dataclass(frozen=True)
class FaultConfig:
    """The five fault levels of a world (every one 0 by default: no fault; see docs/envs.md, "Faults").

    Attributes:
        attrition_rate: Probability that an agent fails permanently during the episode, at a
            step uniform in ``{1, …, max_cycles}``; a failed agent stops and stays as an
            obstacle. In ``[0, 1]``.
        stuck_rate: Probability that an agent's actuators stall during the episode (same law
            of onset); from then on its actions are ignored. In ``[0, 1]``.
        byzantine_rate: Probability that an agent reports a false position to its peers for
            the whole episode, displaced by ``BYZANTINE_SHIFT · sense_radius``. In ``[0, 1]``.
        obs_delay: Every observation is this many steps old (the first ``obs_delay`` steps
            repeat the reset observation). An integer in ``[0, max_cycles]``.
        link_loss: Probability that each occupied peer slot is lost (zeroed and masked),
            independently per slot, agent and step. In ``[0, 1]``.
    """

    attrition_rate: float = 0.0
    stuck_rate: float = 0.0
    byzantine_rate: float = 0.0
    obs_delay: int = 0
    link_loss: float = 0.0

    def __post_init__(self) -> None:
        for name in ("attrition_rate", "stuck_rate", "byzantine_rate", "link_loss"):
            _number(name, getattr(self, name), 0, 1)
        _int_at_least("obs_delay", self.obs_delay, 0)

    @property
    def active(self) -> bool:
        """True if any fault is on (a level above 0)."""
        return any(getattr(self, f.name) > 0 for f in fields(self))

    def check_horizon(self, max_cycles: int) -> None:
        """Refuse a delay longer than the episode (``max_cycles`` steps)."""
        require(
            self.obs_delay <= max_cycles, "obs_delay", self.obs_delay, f"an integer in [0, max_cycles = {max_cycles}]"
        )

    @classmethod
    def field_names(cls) -> list[str]:
        """The fault options, in order."""
        return [f.name for f in fields(cls)]


@dataclass(frozen=True)
class TrackingConfig(WorldConfig):
    """Tracking: one target on an oscillatory path, coordinates for ``L = 100``.

    Attributes:
        center_low: Lower bound of the path centre ``c ~ U[low, high]²``.
        center_high: Upper bound of the path centre.
        amplitude_low: Lower bound of the amplitudes ``A ~ U[low, high]²``.
        amplitude_high: Upper bound of the amplitudes.
        omega_x: Angular frequency of the x oscillation (per step).
        omega_y: Angular frequency of the y oscillation (per step).
        clip_low: The target is clipped into ``[clip_low, clip_high]²``.
        clip_high: Upper clip bound.
    """

    center_low: float = 35.0
    center_high: float = 65.0
    amplitude_low: float = 8.0
    amplitude_high: float = 16.0
    omega_x: float = 0.05
    omega_y: float = 0.037
    clip_low: float = 10.0
    clip_high: float = 90.0

    max_targets: ClassVar[int] = 1

    def __post_init__(self) -> None:
        for name in ("center_low", "center_high", "clip_low", "clip_high"):
            _number(name, getattr(self, name), 0, 100)
        for name in ("amplitude_low", "amplitude_high"):
            _number(name, getattr(self, name), 0)
        _number("omega_x", self.omega_x)
        _number("omega_y", self.omega_y)
        _ordered("center_low", self.center_low, "center_high", self.center_high)
        _ordered("amplitude_low", self.amplitude_low, "amplitude_high", self.amplitude_high)
        _ordered("clip_low", self.clip_low, "clip_high", self.clip_high)
        super().__post_init__()


def _check_grid(cfg: CoverageConfig | MultiGoalConfig) -> None:
    """Grid bounds in ``[0, 100]`` and a jitter that keeps every jittered cell centre in the arena."""
    _number("grid_low", cfg.grid_low, 0, 100)
    _number("grid_high", cfg.grid_high, 0, 100)
    require(cfg.grid_low < cfg.grid_high, "grid_low", cfg.grid_low, f"below grid_high={cfg.grid_high!r}")
    half_cell = (cfg.grid_high - cfg.grid_low) / (2 * cfg.grid_cells)
    room = min(cfg.grid_low + half_cell, 100 - (cfg.grid_high - half_cell))
    _number("jitter", cfg.jitter, 0, room)


@dataclass(frozen=True)
class CoverageConfig(WorldConfig):
    """Coverage (the paper's "Dispersion"): 9 jittered anchors at the centres of a 3×3 grid.

    Attributes:
        grid_low: The 3×3 cells tile ``[grid_low, grid_high]²``; anchors start at the cell centres.
        grid_high: Upper end of the grid.
        jitter: Each anchor is jittered by ``U[−jitter, jitter]²``.
        lloyd_lattice: Lattice points per axis for the shaped reward's Lloyd cost.
    """

    grid_low: float = 14.0
    grid_high: float = 86.0
    jitter: float = 6.0
    lloyd_lattice: int = 16

    max_targets: ClassVar[int] = 9
    #: Cells per axis of the anchor grid.
    grid_cells: ClassVar[int] = 3

    def __post_init__(self) -> None:
        _check_grid(self)
        require(
            is_int(self.lloyd_lattice) and 2 <= self.lloyd_lattice <= MAX_LLOYD_LATTICE,
            "lloyd_lattice",
            self.lloyd_lattice,
            f"an integer in [2, {MAX_LLOYD_LATTICE}]",
        )
        super().__post_init__()

    def _fixed_bytes(self) -> int:
        # The reward's lattice: its points, their nearest distances and indices.
        return 4 * 8 * int(self.lloyd_lattice) ** 2


@dataclass(frozen=True)
class MultiGoalConfig(WorldConfig):
    """MultiGoal: 3 goals at the centres of 3 of the 4 cells of a 2×2 grid, jittered.

    Attributes:
        grid_low: The 2×2 cells tile ``[grid_low, grid_high]²``; goals start at the cell centres.
        grid_high: Upper end of the grid.
        jitter: Each goal is jittered by ``U[−jitter, jitter]²``.
        n_goals: Number of goals drawn from the 4 grid cells.
    """

    grid_low: float = 16.0
    grid_high: float = 84.0
    jitter: float = 5.0
    n_goals: int = 3

    max_targets: ClassVar[int] = 4
    #: Cells per axis of the goal grid.
    grid_cells: ClassVar[int] = 2

    def __post_init__(self) -> None:
        _check_grid(self)
        require(is_int(self.n_goals) and 1 <= self.n_goals <= 4, "n_goals", self.n_goals, "an integer in [1, 4]")
        super().__post_init__()
