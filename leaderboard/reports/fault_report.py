"""The faults study's table and degradation figure (:mod:`leaderboard.studies.faults`), from its records.

A record with ``faults`` (one fault above 0) belongs to that fault's row at that level; a
record without is the plain episode, level 0 of every fault. Scores are each cell's final
task metric in seed order, so that the bootstrap draws the same resamples whatever order
the workers finished in.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from leaderboard.evaluation import metrics as M
from leaderboard.evaluation.episode_spec import method_variant
from leaderboard.evaluation.safety import SAFETY_COLUMNS, safety_cells
from leaderboard.evaluation.scenarios import ordered_scenarios, scenario_label
from leaderboard.reports.figures import method_colours
from leaderboard.sandbox.factories import display_name
from leaderboard.stats import Interval, iqm_interval
from spin_envs.config import FaultConfig

__all__ = ["FAULT_TITLES", "degradation_figure", "fault_cells", "fault_table"]

Records = Sequence[Mapping[str, Any]]
#: Each fault's name in the table and figure, with the unit of its level.
FAULT_TITLES: Mapping[str, str] = {
    "attrition_rate": "attrition (fraction failing)",
    "stuck_rate": "stuck actuators (fraction)",
    "byzantine_rate": "byzantine positions (fraction)",
    "obs_delay": "observation delay (steps)",
    "link_loss": "link loss (per slot and step)",
}
#: A cell: (scenario, fault, level, method label).
Cell = tuple[str, str, float, str]


def _method(record: Mapping[str, Any]) -> str:
    return display_name(str(record["policy"]), record.get("coupling"), method_variant(record))


def fault_cells(records: Records) -> dict[Cell, list[Mapping[str, Any]]]:
    """The records of each (scenario, fault, level, method), in seed order; the plain ones in every fault's level 0."""
    seen = [f for f in FaultConfig.field_names() if any(f in (r.get("faults") or {}) for r in records)]
    cells: dict[Cell, list[Mapping[str, Any]]] = {}
    for r in sorted(records, key=lambda r: int(r["seed"])):
        faults = r.get("faults") or {}
        where = [(f, float(v)) for f, v in faults.items()] if faults else [(f, 0.0) for f in seen]
        for fault, level in where:
            cells.setdefault((str(r["scenario"]), fault, level, _method(r)), []).append(r)
    return cells


def _finals(group: Sequence[Mapping[str, Any]]) -> list[float]:
    return [float(r["final"]) for r in group]


def _lost(fault: str, group: Sequence[Mapping[str, Any]]) -> float | None:
    """The mean fraction of the swarm lost (attrition only; 0 for the plain episodes)."""
    if fault != "attrition_rate":
        return None
    return float(np.mean([float(r.get("lost_fraction", 0.0)) for r in group]))


def _ordered(cells: Mapping[Cell, Any]) -> list[Cell]:
    scenarios = ordered_scenarios({c[0] for c in cells})
    faults = [f for f in FaultConfig.field_names() if any(c[1] == f for c in cells)]
    methods = list(dict.fromkeys(c[3] for c in cells))
    rank = {(s, f): i for i, (s, f) in enumerate(itertools.product(scenarios, faults))}
    return sorted(cells, key=lambda c: (rank[(c[0], c[1])], c[2], methods.index(c[3])))


def _level_text(fault: str, level: float) -> str:
    return str(int(level)) if fault == "obs_delay" else f"{level:g}"


def fault_table(records: Records) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[str]]:
    """Rows per scenario, fault, level and method: seeds, IQM [95% CI] of the final metric, fraction lost, safety."""
    cells = fault_cells(records)
    md: list[dict[str, Any]] = []
    csv: list[dict[str, Any]] = []
    for cell in _ordered(cells):
        scenario, fault, level, method = cell
        group = cells[cell]
        est = iqm_interval(_finals(group))
        lost = _lost(fault, group)
        wiped = sum(bool(r.get("wiped_out")) for r in group)
        safety_md, safety_csv = safety_cells(group)
        base = {"Scenario": scenario_label(scenario), "Fault": fault, "Level": _level_text(fault, level)}
        md.append(
            base
            | {"Method": method, "Seeds": len(group)}
            | {"Final IQM [95% CI]": f"{est.point:.3f} [{est.low:.3f}, {est.high:.3f}]"}
            | {"Lost": "" if lost is None else f"{lost:.2f}"}
            | safety_md
        )
        csv.append(
            {"scenario": scenario, "fault": fault, "level": level, "method": method, "seeds": len(group)}
            | {"iqm": est.point, "iqm_ci_low": est.low, "iqm_ci_high": est.high}
            | {"mean": float(np.mean(_finals(group))), "lost_fraction": lost, "wiped_out": wiped}
            | safety_csv
        )
    columns = ["Scenario", "Fault", "Level", "Method", "Seeds", "Final IQM [95% CI]", "Lost", *SAFETY_COLUMNS.values()]
    return md, csv, columns


def degradation_figure(records: Records, path: str | Path) -> Path:
    """One panel per fault (columns) and scenario (rows): each method's IQM against the level, its 95% interval as a band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = fault_cells(records)
    scenarios = ordered_scenarios({c[0] for c in cells})
    faults = [f for f in FaultConfig.field_names() if any(c[1] == f for c in cells)]
    methods = list(dict.fromkeys(c[3] for c in cells))
    colours = method_colours(methods)
    fig, axes = plt.subplots(
        len(scenarios), len(faults), figsize=(3.2 * len(faults), 2.6 * len(scenarios) + 0.6), squeeze=False
    )
    estimates: dict[Cell, Interval] = {c: iqm_interval(_finals(g)) for c, g in cells.items()}
    for (i, scenario), (j, fault) in itertools.product(enumerate(scenarios), enumerate(faults)):
        ax = axes[i][j]
        for method in methods:
            keys = sorted(c for c in estimates if c[0] == scenario and c[1] == fault and c[3] == method)
            if not keys:
                continue
            x = [c[2] for c in keys]
            est = [estimates[c] for c in keys]
            colour = colours[method]
            ax.plot(x, [e.point for e in est], "o-", color=colour, ms=3, lw=1.2, label=method)
            ax.fill_between(x, [e.low for e in est], [e.high for e in est], color=colour, alpha=0.18, lw=0)
        arrow = "↑" if M.higher_is_better(scenario) else "↓"
        ax.set_title(f"{scenario_label(scenario)}: {fault}", fontsize=9)
        ax.set_xlabel(FAULT_TITLES.get(fault, fault), fontsize=8)
        if j == 0:
            ax.set_ylabel(f"final metric, IQM ({arrow} better)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, lw=0.5)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=max(len(methods), 1), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
