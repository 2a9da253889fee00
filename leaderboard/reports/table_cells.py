"""The cells every summary table shares: method labels, record groups, ``mean ± std`` and IQM cells."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from leaderboard.evaluation.scenarios import ordered_scenarios
from leaderboard.sandbox.factories import display_name
from leaderboard.stats import Interval, iqm_interval

#: Rows of a table: one dict per row, keyed by column.
Rows = list[dict[str, Any]]


def label(record: Mapping[str, Any]) -> str:
    """The method label of a record (``SPIN``, ``SPIN (interference)``, ``APF``…)."""
    return display_name(record["policy"], record.get("coupling"), record.get("variant"))


def group_records(records: Iterable[Mapping[str, Any]], key: Callable[[Mapping[str, Any]], Any]) -> dict[Any, list]:
    """Records grouped by ``key``, groups in order of first appearance."""
    groups: dict[Any, list] = {}
    for r in records:
        groups.setdefault(key(r), []).append(r)
    return groups


def mean_std(
    group: Sequence[Mapping[str, Any]], name: str, where: Callable[[Any], Any] = lambda r: r
) -> tuple[float, float]:
    """Mean and population std of ``name`` over the group (in ``where(record)``); NaN if none has it."""
    values = np.array([float(where(r)[name]) for r in group if where(r).get(name) is not None])
    return (float(values.mean()), float(values.std(ddof=0))) if values.size else (float("nan"), float("nan"))


def pm_text(mean: float, std: float, digits: int = 3) -> str:
    """``mean ± std`` as Markdown cell text."""
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


#: Markdown header of the IQM cells (Table 2 prefixes it with the scenario's column).
IQM_COLUMN = "IQM [95% CI]"


def record_ids(record: Mapping[str, Any]) -> dict[str, Any]:
    """The names of a row's scenario and method as ``results.jsonl`` writes them."""
    return {"scenario": record["scenario"], "method": record["policy"]} | {
        k: record.get(k) for k in ("coupling", "variant")
    }


def iqm_of(group: Sequence[Mapping[str, Any]], name: str = "final") -> Interval:
    """IQM of ``name`` over the group's seeds, with its 95% stratified-bootstrap interval."""
    return iqm_interval([float(r[name]) for r in group if r.get(name) is not None])


def iqm_csv(est: Interval | None, prefix: str = "") -> dict[str, float | None]:
    """The CSV columns ``{prefix}iqm``, ``…_ci_low``, ``…_ci_high`` of an interval (None: empty)."""
    values = (None, None, None) if est is None else (est.point, est.low, est.high)
    return dict(zip((f"{prefix}iqm", f"{prefix}iqm_ci_low", f"{prefix}iqm_ci_high"), values, strict=True))


def iqm_md(est: Interval, digits: int = 3) -> str:
    """``point [low, high]`` as Markdown cell text."""
    return f"{est.point:.{digits}f} [{est.low:.{digits}f}, {est.high:.{digits}f}]"


def scenario_rank(names: Iterable[str]) -> dict[str, int]:
    """Position of each scenario name in registration order (an unregistered one raises)."""
    return {name: i for i, name in enumerate(ordered_scenarios(names))}
