"""APF-Velocity: the paper's artificial-potential-field baseline (docs/baselines.md).

Per step and agent, all agents at once::

    u_i = k_a (goal_i − x_i) + k_r Σ_{j ≠ i, d_ij ≤ 15} (x_i − x_j) / max(d_ij, 1)³ + k_b B(x_i)

with ``B`` the soft inward wall field of margin 18
(:func:`~spin_policies.base.boundary_field`). The goal comes from the scenario's goal
points by what they are (``Scenario.target_kind``, :func:`~spin_policies.targets.assign_goals`):
points to follow (``"target"``, Tracking's target) give a ring of radius ``ring_radius``
around the nearest (0 by default, as in the paper's row: the target itself); points to
split over (``"goal"``, MultiGoal) a ring slot of radius ``slot_radius`` = 6.5 around the
nearest goal (slot index = rank by agent index among the agents of that goal); anchors
(Coverage) the ranked anchor, the same rule as SPIN
(:func:`~spin_policies.targets.ranked_anchor_goals`).

``u`` becomes the behaviour distribution ``P = [(1 − pin)·dir(u), pin]`` over
``[N, S, E, W, pin]`` and the action ``[P_pin, P_W, P_E, P_S, P_N]``; the policy entropy
is that of ``P``. Constants are the paper's; each scenario has its own gains, and a
scenario the paper did not run takes those of the built-in scenario with the same target
kind (:func:`~spin_policies.base.per_scenario`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from scipy.spatial import cKDTree

from spin_envs.config import is_number, require
from spin_policies.base import (
    BasePolicy,
    FloatArray,
    JointView,
    PolicyContext,
    boundary_field,
    control_to_distribution,
    distribution_to_action,
    per_scenario,
)
from spin_policies.targets import assign_goals


def _check_nonneg(owner: str, name: str, value: float) -> None:
    require(is_number(value) and value >= 0, f"{owner}.{name}", value, "a finite number >= 0")


def _check_positive(owner: str, name: str, value: float) -> None:
    _check_nonneg(owner, name, value)
    require(value > 0, f"{owner}.{name}", value, "a finite number > 0")


def _check_probability(owner: str, name: str, value: float) -> None:
    _check_nonneg(owner, name, value)
    require(value < 1, f"{owner}.{name}", value, "a number in [0, 1)")


@dataclass(frozen=True)
class ApfGains:
    """The gains of one scenario.

    Attributes:
        attraction: ``k_a`` on ``goal − x``.
        repulsion: ``k_r`` on the peer repulsion.
        boundary: ``k_b`` on the wall field ``B``.
        pin: Probability of the ``pin`` behaviour (the ``hold`` action entry).
    """

    attraction: float
    repulsion: float
    boundary: float
    pin: float

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_nonneg("ApfGains", f.name, getattr(self, f.name))
        _check_probability("ApfGains", "pin", self.pin)


@dataclass(frozen=True)
class ApfConfig:
    """APF-Velocity configuration; defaults are the paper's.

    The gains are per scenario, one field named after each built-in scenario; a scenario
    without a field takes the gains of the built-in one whose targets are of its kind.

    Attributes:
        tracking: Gains in Tracking, ``(k_a, k_r, k_b, pin) = (0.95, 16, 0.55, 0.05)``.
        multi_goal: Gains in MultiGoal, ``(0.92, 14, 0.40, 0.05)``.
        coverage: Gains in Coverage, ``(0.55, 18, 0.85, 0.08)``.
        ring_radius: Points to follow (Tracking's target): radius of the ring of slots
            around it (0: every agent is attracted to the target itself, the paper's row).
        slot_radius: Points to split over (MultiGoal's goals): radius of each goal's ring of slots.
        repulsion_radius: Only peers within this distance repel.
        boundary_margin: Width ``m`` of the wall field.
    """

    tracking: ApfGains = ApfGains(0.95, 16.0, 0.55, 0.05)
    multi_goal: ApfGains = ApfGains(0.92, 14.0, 0.40, 0.05)
    coverage: ApfGains = ApfGains(0.55, 18.0, 0.85, 0.08)
    ring_radius: float = 0.0
    slot_radius: float = 6.5
    repulsion_radius: float = 15.0
    boundary_margin: float = 18.0

    def __post_init__(self) -> None:
        for f in fields(self):
            if isinstance(f.default, ApfGains) and not isinstance(getattr(self, f.name), ApfGains):
                raise TypeError(f"ApfConfig.{f.name} must be an ApfGains, got {type(getattr(self, f.name)).__name__}")
        _check_nonneg("ApfConfig", "ring_radius", self.ring_radius)
        _check_nonneg("ApfConfig", "slot_radius", self.slot_radius)
        _check_positive("ApfConfig", "repulsion_radius", self.repulsion_radius)
        _check_positive("ApfConfig", "boundary_margin", self.boundary_margin)

    def by_scenario(self) -> dict[str, ApfGains]:
        """The gains per built-in scenario (:func:`~spin_policies.base.per_scenario`)."""
        return {"tracking": self.tracking, "multi_goal": self.multi_goal, "coverage": self.coverage}

    def ring(self, target_kind: str) -> float:
        """Slot-ring radius around the points of a ``target_kind`` (unused for anchors)."""
        return self.slot_radius if target_kind == "goal" else self.ring_radius


def radial_pair_sum(
    positions: FloatArray,
    weight: Callable[[FloatArray], FloatArray],
    radius: float | None = None,
    dense_max: int = 128,
) -> FloatArray:
    """``Σ_{j≠i, d_ij ≤ radius} (x_i − x_j)·weight(d_ij)`` for every agent ``i``: ``(N, 2)``.

    The repulsion terms of APF and CBBA. Dense ``N×N`` for ``N ≤ dense_max``;
    above it a KD-tree's pair list when ``radius`` is set, else dense blocks of
    ``dense_max`` rows (memory ``O(dense_max·N)``).

    Args:
        positions: ``(N, 2)``.
        weight: Vectorised ``d (…) → w (…)``, evaluated on pair distances.
        radius: Only pairs with ``d_ij ≤ radius`` count; ``None`` counts every pair.
        dense_max: Largest ``N`` handled with one dense matrix.
    """
    x = np.asarray(positions, dtype=np.float64)
    n = len(x)
    out = np.zeros_like(x)
    if n < 2:
        return out
    if n > dense_max and radius is not None:
        pairs = cKDTree(x).query_pairs(radius, output_type="ndarray")
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            diff = x[i] - x[j]
            term = diff * weight(np.sqrt(np.einsum("pk,pk->p", diff, diff)))[:, None]
            for axis in range(2):
                out[:, axis] = np.bincount(i, term[:, axis], n) - np.bincount(j, term[:, axis], n)
        return out
    block = n if n <= dense_max else dense_max
    for start in range(0, n, block):
        rows = slice(start, min(start + block, n))
        diff = x[rows, None, :] - x[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        w = weight(dist)
        keep = np.ones_like(dist, dtype=bool) if radius is None else dist <= radius
        keep[np.arange(rows.stop - rows.start), np.arange(rows.start, rows.stop)] = False
        out[rows] = np.einsum("ij,ijk->ik", np.where(keep, w, 0.0), diff)
    return out


def apf_repulsion(positions: FloatArray, radius: float) -> FloatArray:
    """``Σ_{j ≠ i, d_ij ≤ radius} (x_i − x_j) / max(d_ij, 1)³`` ``(N, 2)``."""
    return radial_pair_sum(positions, lambda d: np.maximum(d, 1.0) ** -3, radius=radius)


class ApfPolicy(BasePolicy):
    """APF-Velocity, stateless; see the module docstring for the control law.

    Args:
        context: What the policy knows of the env.
        config: An :class:`ApfConfig`; ``None`` takes the paper's defaults.

    ``behaviour_distribution()`` returns the ``(N, 5)`` ``P`` over ``[N, S, E, W, pin]``.
    """

    config_cls = ApfConfig

    def __init__(self, context: PolicyContext, config: ApfConfig | None = None) -> None:
        super().__init__(context, config)
        self.gains: ApfGains = per_scenario(self.config.by_scenario(), self.task, "ApfConfig")

    def control(self, view: JointView) -> FloatArray:
        """The control vector ``u`` ``(N, 2)``."""
        cfg, ctx, g = self.config, self.context, self.gains
        x = view.positions
        kind = self.task.target_kind
        goal = assign_goals(kind, x, self.goal_points(view), cfg.ring(kind))
        return (
            g.attraction * (goal - x)
            + g.repulsion * apf_repulsion(x, cfg.repulsion_radius)
            + g.boundary * boundary_field(x, ctx.arena_size, cfg.boundary_margin)
        )

    def _act(self, view: JointView) -> tuple[FloatArray, FloatArray]:
        p = control_to_distribution(self.control(view), self.gains.pin)
        return distribution_to_action(p), p
