"""``spin-leaderboard diagnostics``: the paper's Fig 2, six panels per scenario (:mod:`leaderboard.studies.paper`)."""

from __future__ import annotations

from leaderboard.cli.base import SweepCommand

__all__ = ["Diagnostics"]


class Diagnostics(SweepCommand):
    """Per-step traces of the task metric, the cliques and the policy entropy."""

    name = "diagnostics"
    help = "Fig 2: six panels per scenario: task metric, clique count, clique size, policy entropy over time, ..."
