"""spin-bench's leaderboard: score swarm policies and reproduce the SPIN paper's studies.

The public API is the evaluator's (:mod:`leaderboard.evaluate`): :func:`evaluate` scores a
policy on seeds, :func:`score` one rollout, :func:`run_episode` one :class:`EpisodeSpec`.
The command line is :mod:`leaderboard.cli` (``spin-leaderboard``). The package is a house of
layers whose imports run one way (docs/architecture.md)::

    cli -> studies -> {execution, reports} -> {evaluation, storage} -> sandbox -> spin_*

with :mod:`leaderboard.stats`, :mod:`leaderboard.methods` and :mod:`leaderboard.argtypes`
below them all.

The names are loaded on first use, so that importing the package (as ``spin-leaderboard``
does before it chooses its thread settings) imports nothing else.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from leaderboard.evaluate import (
        RECORD_METRICS,
        EpisodeSpec,
        PolicyError,
        Rollout,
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


def __getattr__(name: str) -> Any:
    # ``leaderboard.evaluate`` is the module, which is callable as its ``evaluate`` function.
    if name in __all__:
        module = importlib.import_module("leaderboard.evaluate")
        return module if name == "evaluate" else getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
