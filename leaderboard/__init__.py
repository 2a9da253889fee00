"""spin-bench's leaderboard: score swarm policies and reproduce the SPIN paper's studies.

The public API is the evaluator's (:mod:`leaderboard.evaluate`): :func:`evaluate` scores a
policy on seeds, :func:`score` one rollout, :func:`run_episode` one :class:`EpisodeSpec`.
The command line is :mod:`leaderboard.cli` (``spin-leaderboard``). The package is a house of
layers whose imports run one way (docs/architecture.md)::

    cli -> studies -> {execution, reports} -> {evaluation, storage} -> sandbox -> spin_*

with :mod:`leaderboard.stats`, :mod:`leaderboard.methods` and :mod:`leaderboard.argtypes`
below them all.
"""

from __future__ import annotations

# ``leaderboard.evaluate`` is the function; ``from leaderboard.evaluate import …`` still finds
# the module, which this import has put in sys.modules.
from leaderboard.evaluate import (
    RECORD_METRICS,
    EpisodeSpec,
    PolicyError,
    evaluate,
    provenance,
    record_problem,
    rollout,
    run_episode,
    score,
)

__all__ = [
    "RECORD_METRICS",
    "EpisodeSpec",
    "PolicyError",
    "evaluate",
    "provenance",
    "record_problem",
    "rollout",
    "run_episode",
    "score",
]
