"""Body contacts: when two bodies overlap and when a body touches a wall, and what the reward charges.

The one definition of both, shared by the safety penalties of the shaped reward
(``WorldConfig.overlap_penalty`` and ``wall_penalty``, applied by
:class:`~spin_envs.world.BatchedWorld`) and the leaderboard's safety metrics (overlap events,
overlap fraction, wall contacts):

- agents ``i`` and ``j`` overlap when ``‖x_i − x_j‖ < 2·body_radius − CONTACT_TOLERANCE``;
- agent ``i`` touches a wall when ``min(x, L − x) < body_radius − CONTACT_TOLERANCE`` on
  either axis (the world clamps centres, not bodies, into the arena, so a body that hit a
  wall counts).

Both tests are strict; :data:`CONTACT_TOLERANCE` is the slack the world's body exclusion is
allowed, so that a pair it has just pushed apart to the contact distance does not count.
The pair scan is the compiled :func:`spin_envs.kernels.body_contacts`, batched over copies
(a cell grid for large swarms) and on the world's threads.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spin_envs import kernels
from spin_envs.config import WorldConfig

__all__ = [
    "CONTACT_TOLERANCE",
    "body_contacts",
    "overlap_threshold",
    "penalties_on",
    "safety_penalties",
    "wall_reach",
]

#: Slack below the contact distances that the world's body exclusion is allowed.
CONTACT_TOLERANCE = 1e-6


def overlap_threshold(body_radius: float) -> float:
    """The centre distance below which two bodies overlap: ``2·body_radius − CONTACT_TOLERANCE``."""
    return 2.0 * float(body_radius) - CONTACT_TOLERANCE


def wall_reach(body_radius: float) -> float:
    """The distance to a wall below which a body touches it: ``body_radius − CONTACT_TOLERANCE``."""
    return float(body_radius) - CONTACT_TOLERANCE


def body_contacts(
    positions: ArrayLike, body_radius: float, arena_size: float | None = None
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Overlapping peers and wall contact of every agent.

    Args:
        positions: ``(..., N, 2)`` finite positions (any leading axes: copies, steps).
        body_radius: Body radius ``r >= 0`` (0: point agents, which never touch).
        arena_size: Side ``L`` of the arena ``[0, L]²``; ``None``: no wall test (every wall
            flag False).

    Returns:
        ``(overlaps (..., N) int64, walls (..., N) bool)``: how many peers each agent
        overlaps (an overlapping pair counts for both), and whether it touches a wall.
    """
    pos = np.asarray(positions, dtype=np.float64)
    lead, n = pos.shape[:-2], pos.shape[-2]
    flat = np.ascontiguousarray(pos.reshape(-1, n, 2))
    threshold = overlap_threshold(body_radius)
    if arena_size is None:
        # The side only sizes the cell grid here; any finite positions are binned correctly.
        side = max(float(flat.max(initial=0.0)), threshold, 1.0)
        reach = -np.inf
    else:
        side, reach = float(arena_size), wall_reach(body_radius)
    overlaps = np.empty(flat.shape[:2], np.int64)
    walls = np.empty(flat.shape[:2], np.bool_)
    kernels.body_contacts(flat, threshold, reach, side, overlaps, walls, kernels.grid_for(n))
    return overlaps.reshape(*lead, n), walls.reshape(*lead, n)


def penalties_on(cfg: WorldConfig) -> bool:
    """Whether the shaped reward of ``cfg`` charges contacts (a weight above 0)."""
    return cfg.reward_mode == "shaped" and (cfg.overlap_penalty > 0 or cfg.wall_penalty > 0)


def safety_penalties(positions: NDArray[np.float64], cfg: WorldConfig) -> NDArray[np.float64]:
    """Each agent's safety penalty ``(E, N)``: ``overlap_penalty · overlaps + wall_penalty · [touches a wall]``.

    The contacts are those of bodies of radius ``body_radius + penalty_clearance``: with a
    clearance above 0 near contacts pay too (the safety metrics keep the true radius).

    Args:
        positions: ``(E, N, 2)`` true positions after the step.
        cfg: The world's config (its weights, ``body_radius``, ``penalty_clearance`` and ``arena_size``).
    """
    overlaps, walls = body_contacts(positions, cfg.body_radius + cfg.penalty_clearance, cfg.arena_size)
    penalty: NDArray[np.float64] = cfg.overlap_penalty * overlaps + cfg.wall_penalty * walls
    return penalty
