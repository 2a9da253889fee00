"""What a stored record must hold to be used: every metric a finite number, complete traces.

:func:`record_problem` is asked of every record an episode produces (an invalid one is a
failed cell, never stored) and of every record a rerun would reuse (an invalid one is run
again), so that a table never averages over fewer seeds than it shows, nor over a NaN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from leaderboard.evaluation import safety

__all__ = ["FINAL_ARRAYS", "RECORD_METRICS", "STATE_TRACES", "STEP_TRACES", "record_problem"]

#: The metrics of every record, each a finite number (an integer for the counts).
RECORD_METRICS: tuple[str, ...] = (
    "initial", "final", "improvement", "p90", "mad", "path_length", "policy_entropy", "policy_entropy_final",
    "spatial_entropy", "voronoi_variance", "lloyd_cost", "lloyd_cost_initial", "coverage_ratio", "min_distance",
    "overlaps", "min_distance_episode", "overlaps_episode", "steps_to_90", "clique_count_final", "clique_size_final",
    *safety.SAFETY_METRICS,
)  # fmt: skip
#: The one legitimate infinity: the minimum pairwise distance of a single agent.
_UNBOUNDED_FOR_ONE = ("min_distance", "min_distance_episode", "min_separation")
#: Per-state traces (T + 1 values), per-step traces (T values) and final arrays of a record.
STATE_TRACES: tuple[str, ...] = ("task", "clique_count", "clique_size")
STEP_TRACES: tuple[str, ...] = ("policy_entropy",)
FINAL_ARRAYS: tuple[str, ...] = ("final_positions", "final_targets")


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _trace_problem(traces: Any, steps: int, n_agents: int) -> str | None:
    if not isinstance(traces, Mapping):
        return "it has no traces"
    for name, length in [(n, steps + 1) for n in STATE_TRACES] + [(n, steps) for n in STEP_TRACES]:
        values = traces.get(name)
        if not isinstance(values, list) or len(values) != length or not all(_is_real(v) for v in values):
            return f"trace {name!r} is not {length} numbers"
        if not np.all(np.isfinite(values)):
            return f"trace {name!r} is not finite"
    for name in FINAL_ARRAYS:
        try:
            array = np.asarray(traces.get(name), dtype=np.float64)
        except (TypeError, ValueError):
            return f"{name!r} is not a numeric array"
        if array.ndim != 2 or array.shape[1] != 2 or not np.all(np.isfinite(array)):
            return f"{name!r} is not a finite (K, 2) array"
    if len(traces["final_positions"]) != n_agents:
        return f"'final_positions' does not hold {n_agents} agents"
    return None


def record_problem(record: Mapping[str, Any], need_traces: bool = False) -> str | None:
    """Why a stored record cannot be used, or ``None`` if it can.

    Every metric of :data:`RECORD_METRICS` must be a finite number (``min_distance`` may be
    ``inf`` for a single agent); with ``need_traces`` the traces must be complete and finite.
    """
    n_agents, steps = record.get("n_agents"), record.get("steps")
    if not (isinstance(n_agents, int) and isinstance(steps, int)) or isinstance(n_agents, bool):
        return "it has no valid n_agents or steps"
    bad = []
    for name in RECORD_METRICS:
        value = record.get(name)
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            bad.append(f"{name}={value!r}")
        elif not math.isfinite(value) and not (n_agents == 1 and name in _UNBOUNDED_FOR_ONE and value > 0):
            bad.append(f"{name}={value!r}")
    if bad:
        return f"metrics {', '.join(bad[:4])}{' …' if len(bad) > 4 else ''} are not finite numbers"
    if need_traces:
        return _trace_problem(record.get("traces"), steps, n_agents)
    return None
