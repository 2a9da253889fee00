"""The public entry of the evaluator: ``from leaderboard.evaluate import evaluate``.

Every policy, built-in or third-party, is scored by one module,
:mod:`leaderboard.evaluation.evaluate`; this module re-exports its API so that the import
path users know stays the same. Code inside the leaderboard imports the evaluation layer
directly.
"""

from __future__ import annotations

from leaderboard.evaluation.evaluate import (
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
