"""Collision-safety metrics of an episode, from the ground-truth trajectory after each step.

``trajectory`` is ``(T + 1, N, 2)``: the start, then the state after each of the ``T`` steps.
Every metric reads the ``T`` post-step states only (the start is the env's, not the policy's),
so they measure what the swarm did with the env's body exclusion already applied: the env
separates overlapping bodies after moving them (``spin_envs.core``), and what these metrics
count is the overlap that exclusion left, or that a crowd of agents pushed back into one another.

- :func:`overlap_events`: overlapping pairs (centres closer than ``2·body_radius − tol``),
  summed over the post-step states: a pair that stays overlapped for 3 steps is 3 events;
- :func:`min_separation`: the smallest centre distance over the post-step states;
- :func:`overlap_fraction`: the share of agent-steps in which the agent overlaps at least
  one other body;
- :func:`wall_contacts`: agent-steps in which a body reaches past the arena's edge (its
  centre closer than ``body_radius − tol`` to a wall; the env clamps centres, not bodies,
  onto the wall, so a body that hit a wall counts).

The overlap and wall tests are the env's own (:mod:`spin_envs.contacts`, one compiled scan),
the ones its safety penalties (``overlap_penalty``, ``wall_penalty``) charge in the shaped reward.

:data:`SAFETY_COLUMNS` names them for the tables. Bad arguments raise ``ValueError``
naming the parameter, its value and what is allowed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from spin_envs.contacts import CONTACT_TOLERANCE, body_contacts

__all__ = [
    "SAFETY_COLUMNS",
    "SAFETY_METRICS",
    "min_separation",
    "overlap_events",
    "overlap_fraction",
    "safety_cells",
    "wall_contacts",
]

#: The record fields, in table order.
SAFETY_METRICS: tuple[str, ...] = ("overlap_events", "overlap_fraction", "min_separation", "wall_contacts")
#: Table headers of the safety metrics (mean over seeds).
SAFETY_COLUMNS: Mapping[str, str] = MappingProxyType(
    {
        "overlap_events": "Overlap events",
        "overlap_fraction": "Overlap frac.",
        "min_separation": "Min. sep.",
        "wall_contacts": "Wall contacts",
    }
)


def safety_cells(group: Sequence[Mapping[str, Any]]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The safety cells of one table row: ``(markdown, csv)``; ``None`` where no record has the metrics.

    Args:
        group: The row's episode records.

    Returns:
        Markdown cells keyed by :data:`SAFETY_COLUMNS` (mean events, mean fraction, smallest
        separation over the episodes, since the worst one is what safety asks about, mean wall contacts) and CSV cells ``<metric>_mean``, ``<metric>_std`` and
        ``min_separation_min``.
    """
    md: dict[str, Any] = {}
    csv: dict[str, Any] = {}
    for name, header in SAFETY_COLUMNS.items():
        values = np.array([float(r[name]) for r in group if r.get(name) is not None])
        finite = values[np.isfinite(values)]
        mean = float(finite.mean()) if finite.size else None
        csv[f"{name}_mean"] = mean
        csv[f"{name}_std"] = float(finite.std(ddof=0)) if finite.size else None
        if name == "min_separation":
            low = float(values.min()) if values.size else None
            csv["min_separation_min"] = low
            md[header] = None if low is None or not np.isfinite(low) else round(low, 3)
        else:
            md[header] = None if mean is None else round(mean, 4 if name == "overlap_fraction" else 1)
    return md, csv


#: Slack below the contact distance that the env's exclusion is allowed (as ``metrics.overlap_count``);
#: the env's own constant, so that these metrics count what its safety penalties charge.
TOLERANCE = CONTACT_TOLERANCE


def _trajectory(value: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[0] < 2 or arr.shape[1] < 1 or arr.shape[2] != 2:
        raise ValueError(f"trajectory must have shape (T + 1, N, 2) with T, N >= 1, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("trajectory must be finite, got NaN or inf")
    return arr


def _radius(name: str, value: float, minimum: float = 0.0) -> float:
    """``value`` if finite and above ``minimum`` (``body_radius`` may be 0: point agents never touch)."""
    if not np.isfinite(value) or value < minimum or (minimum > 0 and value <= 0):
        raise ValueError(f"{name}={value!r} is invalid: expected a finite number >= {minimum}")
    return float(value)


def _overlaps(trajectory: ArrayLike, body_radius: float) -> NDArray[np.int64]:
    """``(T, N)``: how many bodies each agent overlaps in each post-step state (``spin_envs.contacts``)."""
    traj = _trajectory(trajectory)
    overlaps, _ = body_contacts(traj[1:], _radius("body_radius", body_radius))
    return overlaps


def overlap_events(trajectory: ArrayLike, body_radius: float = 2.0) -> int:
    """Overlapping pairs summed over the ``T`` post-step states.

    Args:
        trajectory: ``(T + 1, N, 2)`` positions.
        body_radius: Body radius ``r``; a pair overlaps below ``2r − TOLERANCE``.

    Returns:
        ``Σ_{t=1..T} #{i < j : ‖x_i(t) − x_j(t)‖ < 2r − tol}``.
    """
    return int(_overlaps(trajectory, body_radius).sum()) // 2  # each pair counts for both of its agents


def overlap_fraction(trajectory: ArrayLike, body_radius: float = 2.0) -> float:
    """Share of the ``N·T`` post-step agent-steps in which the agent overlaps another body.

    Args:
        trajectory: ``(T + 1, N, 2)`` positions.
        body_radius: Body radius ``r``.

    Returns:
        A number in ``[0, 1]``.
    """
    overlaps = _overlaps(trajectory, body_radius)
    return int(np.count_nonzero(overlaps)) / overlaps.size


def min_separation(trajectory: ArrayLike) -> float:
    """Smallest centre distance over the ``T`` post-step states (``inf`` for one agent).

    Args:
        trajectory: ``(T + 1, N, 2)`` positions.
    """
    traj = _trajectory(trajectory)
    if traj.shape[1] < 2:
        return float("inf")
    return float(min(np.asarray(cKDTree(p).query(p, k=2)[0])[:, 1].min() for p in traj[1:]))


def wall_contacts(trajectory: ArrayLike, arena_size: float = 100.0, body_radius: float = 2.0) -> int:
    """Post-step agent-steps in which a body reaches past the arena ``[0, L]²``.

    Args:
        trajectory: ``(T + 1, N, 2)`` positions.
        arena_size: Side ``L``.
        body_radius: Body radius ``r``; a body touches a wall when its centre is closer than
            ``r − TOLERANCE`` to it.

    Returns:
        ``#{(t, i) : t >= 1, min(x_i(t), L − x_i(t)) < r − tol on either axis}``.
    """
    traj = _trajectory(trajectory)
    side = _radius("arena_size", arena_size, 1e-12)
    _, walls = body_contacts(traj[1:], _radius("body_radius", body_radius), side)
    return int(np.count_nonzero(walls))
