"""Frozen configuration dataclasses for the swarm world and its scenarios.

Every default is the paper's (SPEC §2). A scenario config subclasses
:class:`WorldConfig` and adds its own target geometry; ``spin_envs.make`` applies
keyword overrides with :func:`dataclasses.replace`, so a misspelled key is an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Literal

RewardMode = Literal["shaped", "zero"]
ExclusionMode = Literal["sequential", "vectorized"]

# Random sequential adsorption of disks jams near an area fraction of 0.547; starts are
# drawn by rejection sampling, so we refuse configurations that come close to it.
MAX_START_PACKING = 0.40


def _require(condition: bool, name: str, value: Any, allowed: str) -> None:
    if not condition:
        raise ValueError(f"{name}={value!r} is invalid: expected {allowed}")


@dataclass(frozen=True)
class WorldConfig:
    """Physical world shared by all scenarios (SPEC §2).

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

    def __post_init__(self) -> None:
        _require(
            isinstance(self.n_agents, int) and not isinstance(self.n_agents, bool) and self.n_agents >= 1,
            "n_agents",
            self.n_agents,
            "an integer >= 1",
        )
        _require(
            math.isfinite(self.arena_size) and self.arena_size > 0, "arena_size", self.arena_size, "a finite number > 0"
        )
        _require(
            isinstance(self.max_cycles, int) and self.max_cycles >= 1, "max_cycles", self.max_cycles, "an integer >= 1"
        )
        _require(self.body_radius >= 0, "body_radius", self.body_radius, "a number >= 0")
        _require(self.sense_radius > 0, "sense_radius", self.sense_radius, "a number > 0")
        _require(isinstance(self.k_max, int) and self.k_max >= 0, "k_max", self.k_max, "an integer >= 0")
        _require(0 <= self.velocity_retention <= 1, "velocity_retention", self.velocity_retention, "a number in [0, 1]")
        _require(self.accel_gain >= 0, "accel_gain", self.accel_gain, "a number >= 0")
        _require(self.max_speed > 0, "max_speed", self.max_speed, "a number > 0")
        _require(-1 <= self.wall_bounce <= 0, "wall_bounce", self.wall_bounce, "a number in [-1, 0]")
        _require(
            0 <= self.push_velocity_factor <= 1, "push_velocity_factor", self.push_velocity_factor, "a number in [0, 1]"
        )
        _require(
            isinstance(self.exclusion_sweeps, int) and self.exclusion_sweeps >= 0,
            "exclusion_sweeps",
            self.exclusion_sweeps,
            "an integer >= 0",
        )
        _require(
            0 <= self.start_margin < self.arena_size / 2,
            "start_margin",
            self.start_margin,
            f"a number in [0, arena_size/2 = {self.arena_size / 2})",
        )
        _require(
            self.exclusion in ("sequential", "vectorized"), "exclusion", self.exclusion, "'sequential' or 'vectorized'"
        )
        _require(self.reward_mode in ("shaped", "zero"), "reward_mode", self.reward_mode, "'shaped' or 'zero'")
        side = self.arena_size - 2 * self.start_margin
        fraction = self.n_agents * math.pi * self.body_radius**2 / side**2
        _require(
            fraction <= MAX_START_PACKING,
            "n_agents",
            self.n_agents,
            f"at most {int(MAX_START_PACKING * side**2 / (math.pi * max(self.body_radius, 1e-9) ** 2))} agents "
            f"for arena_size={self.arena_size} and body_radius={self.body_radius} (start packing fraction "
            f"{fraction:.2f} > {MAX_START_PACKING}); raise arena_size to keep the density",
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
class TrackingConfig(WorldConfig):
    """Tracking: one target on an oscillatory path (SPEC §3), coordinates for ``L = 100``.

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

    def __post_init__(self) -> None:
        super().__post_init__()
        _require(1 <= self.n_goals <= 4, "n_goals", self.n_goals, "an integer in [1, 4]")
