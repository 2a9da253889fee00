"""``spin-leaderboard stress``: the paper's Table 2, crowded swarms (:mod:`leaderboard.studies.paper`)."""

from __future__ import annotations

from leaderboard.cli.base import SweepCommand

__all__ = ["Stress"]


class Stress(SweepCommand):
    """N = 25, 50, 75, 100 with 3 seeds."""

    name = "stress"
    help = "Table 2: crowded swarms, N = 25, 50, 75, 100, 3 seeds; final metric, P90 and MAD"
