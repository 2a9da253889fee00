"""``spin-leaderboard robustness``: the paper's Figs 5–6, noise and dropout (:mod:`leaderboard.studies.paper`)."""

from __future__ import annotations

from leaderboard.cli.base import SweepCommand

__all__ = ["Robustness"]


class Robustness(SweepCommand):
    """Observation noise and coordinate dropout, one axis at a time."""

    name = "robustness"
    help = (
        "Figs 5-6: Gaussian noise sigma in {0, .5, 1, 2, 4} and dropout r in {0, .1, .25, .4, .6}; Tracking, MultiGoal"
    )
    dropout_note = "; noise and dropout levels are swept one at a time"
