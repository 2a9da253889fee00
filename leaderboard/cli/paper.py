"""The paper's sweeps as subcommands: Table 1, Table 2, Figs 5–6 and Fig 2 (:mod:`leaderboard.studies.paper`).

The four share one study and differ only in their table of cells (``sweep_config``), so they
live together; every other subcommand has a module of its own.
"""

from __future__ import annotations

from leaderboard.cli.base import SweepCommand

__all__ = ["Diagnostics", "Robustness", "Run", "Stress"]


class Run(SweepCommand):
    """``spin-leaderboard run``: the three scenarios x the policies x 5 seeds at N = 10, T = 120."""

    name = "run"
    help = "Table 1: the three scenarios x the policies x 5 seeds at N = 10, T = 120, next to the paper's numbers"


class Stress(SweepCommand):
    """``spin-leaderboard stress``: crowded swarms, N = 25, 50, 75, 100 with 3 seeds."""

    name = "stress"
    help = "Table 2: crowded swarms, N = 25, 50, 75, 100, 3 seeds; final metric, P90 and MAD"


class Robustness(SweepCommand):
    """``spin-leaderboard robustness``: observation noise and coordinate dropout, one axis at a time."""

    name = "robustness"
    help = (
        "Figs 5-6: Gaussian noise sigma in {0, .5, 1, 2, 4} and dropout r in {0, .1, .25, .4, .6}; Tracking, MultiGoal"
    )
    dropout_note = "; noise and dropout levels are swept one at a time"


class Diagnostics(SweepCommand):
    """``spin-leaderboard diagnostics``: per-step traces of the task metric, the cliques and the policy entropy."""

    name = "diagnostics"
    help = "Fig 2: six panels per scenario: task metric, clique count, clique size, policy entropy over time, ..."
