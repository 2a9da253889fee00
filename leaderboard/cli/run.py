"""``spin-leaderboard run``: the paper's Table 1 (:mod:`leaderboard.studies.paper`)."""

from __future__ import annotations

from leaderboard.cli.base import SweepCommand

__all__ = ["Run"]


class Run(SweepCommand):
    """The three scenarios x the policies x 5 seeds at N = 10, T = 120."""

    name = "run"
    help = "Table 1: the three scenarios x the policies x 5 seeds at N = 10, T = 120, next to the paper's numbers"
