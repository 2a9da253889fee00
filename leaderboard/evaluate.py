"""The public entry of the evaluator: ``from leaderboard.evaluate import evaluate``.

Every policy, built-in or third-party, is scored by one module,
:mod:`leaderboard.evaluation.evaluate`; this module re-exports its API so that the import
path users know stays the same, and is itself callable as :func:`evaluate`
(``leaderboard.evaluate("apf", "tracking", seeds=[0])``). Code inside the leaderboard
imports the evaluation layer directly.
"""

from __future__ import annotations

import sys
import types
from typing import Any

from leaderboard.evaluation.evaluate import (
    RECORD_METRICS,
    EpisodeSpec,
    PolicyError,
    Rollout,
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
    "Rollout",
    "evaluate",
    "provenance",
    "record_problem",
    "rollout",
    "run_episode",
    "score",
]


class _EvaluatorModule(types.ModuleType):
    """This module, callable as :func:`evaluate`."""

    def __call__(self, *args: Any, **kwargs: Any) -> list[dict[str, Any]]:
        return evaluate(*args, **kwargs)


sys.modules[__name__].__class__ = _EvaluatorModule
