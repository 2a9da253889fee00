"""The table and figure of ``scaling --preset swarm`` (:mod:`leaderboard.studies.swarm`).

One row per (scenario, method, N):

- ``controller_ms_cpu`` / ``controller_ms_wall``: mean time of one ``policy.act`` over every
  step of every episode (CPU time of the episode's process, and wall-clock time);
- ``per_agent_us_cpu``: the controller's CPU time per step divided by ``N``;
- ``loop_ms_cpu`` / ``loop_ms_wall``: the full loop per step (``policy.act`` + ``env.step``);
- ``held_memory_mib``: the probe's resident memory after one step above its process before
  the env was built (the env, the controller's state, and what its first step imported and
  compiled: about 80 MiB at any N); ``step_memory_mib``: the peak during a timed step above
  that (the step's working memory, where a dense ``N × N`` method shows);
- ``final_iqm`` [``final_low``, ``final_high``]: the final task metric, IQM over seeds with its
  95% stratified-bootstrap interval; ``change_pct``: the IQM of the change from the start in
  the metric's good direction, in % of the start's value;
- ``status``: ``ok``, ``skipped: <why>`` (from the probe) or ``failed: <why>`` (an episode).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from leaderboard.evaluation.scenarios import metric_axis_label, scenario_label  # noqa: E402
from leaderboard.reports.figures import method_colours  # noqa: E402  (the same colour per method as every figure)
from leaderboard.reports.table_files import format_markdown_table, write_table  # noqa: E402
from leaderboard.sandbox.factories import display_name  # noqa: E402
from leaderboard.stats import iqm, iqm_interval  # noqa: E402
from leaderboard.storage.files import atomic_write_text  # noqa: E402

__all__ = ["COLUMNS", "figure", "markdown", "table_rows", "write_tables"]

#: Columns of ``table.csv``, in order.
COLUMNS: tuple[str, ...] = (
    "scenario", "method", "n_agents", "arena_size", "seeds", "steps", "controller_ms_cpu", "controller_ms_wall",
    "per_agent_us_cpu", "loop_ms_cpu", "loop_ms_wall", "held_memory_mib", "step_memory_mib", "metric", "final_iqm", "final_low",
    "final_high", "change_pct", "status",
)  # fmt: skip


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if values else None


def table_rows(
    cells: Sequence[Any],
    records: Sequence[Mapping[str, Any]],
    failed: Mapping[tuple[Any, ...], str],
    probe_for: Callable[[Any], Mapping[str, Any]],
) -> list[dict[str, Any]]:
    """One row per cell (see the module docstring), from its probe, records and failures."""
    by_cell: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in records:
        key = (r["scenario"], r["policy"], r.get("coupling"), r.get("variant"), r["n_agents"])
        by_cell.setdefault(key, []).append(r)
    rows = []
    for cell in cells:
        key = (cell.scenario, cell.policy, cell.coupling, cell.variant, cell.n_agents)
        probe = probe_for(cell)
        mine = by_cell.get(key, [])
        row: dict[str, Any] = {
            "scenario": scenario_label(cell.scenario),
            "method": display_name(cell.policy, cell.coupling, cell.variant),
            "n_agents": cell.n_agents,
            "arena_size": round(cell.arena_size, 1),
            "seeds": len(mine),
            "steps": cell.steps,
            "metric": metric_axis_label(cell.scenario),
        }
        if probe.get("skipped"):
            rows.append(row | {"seeds": 0, "status": f"skipped: {probe['skipped']}"})
            continue
        timing = [r.get("timing", {}) for r in mine]
        row["controller_ms_cpu"] = _scaled(
            _mean([t["controller_step_cpu_s"] for t in timing if "controller_step_cpu_s" in t]), 1e3
        )
        row["controller_ms_wall"] = _scaled(
            _mean([t["controller_step_s"] for t in timing if "controller_step_s" in t]), 1e3
        )
        if row["controller_ms_cpu"] is not None:
            row["per_agent_us_cpu"] = row["controller_ms_cpu"] * 1e3 / cell.n_agents
        row["loop_ms_cpu"] = _scaled(_mean([t["loop_cpu_s"] / cell.steps for t in timing if "loop_cpu_s" in t]), 1e3)
        row["loop_ms_wall"] = _scaled(_mean([t["loop_s"] / cell.steps for t in timing if "loop_s" in t]), 1e3)
        for name in ("held_memory", "step_memory"):
            value = probe.get(f"{name}_bytes")
            row[f"{name}_mib"] = None if value is None else value / 2**20
        if mine:
            est = iqm_interval([r["final"] for r in mine])
            row.update(final_iqm=est.point, final_low=est.low, final_high=est.high)
            starts = [abs(r["initial"]) for r in mine]
            if min(starts) > 0:
                row["change_pct"] = 100.0 * iqm([r["improvement"] / abs(r["initial"]) for r in mine])
        row["status"] = f"failed: {failed[key]}" if key in failed else ("ok" if mine else "no episode ran")
        rows.append(row)
    return rows


def _scaled(value: float | None, factor: float) -> float | None:
    return None if value is None else value * factor


def _cell(row: Mapping[str, Any], name: str, digits: int) -> str:
    value = row.get(name)
    return "" if value is None else f"{value:.{digits}f}"


def _number(value: float | None) -> str:
    if value is None:
        return ""
    return f"{value:.3g}" if abs(value) < 1000 else f"{value:,.0f}"


def markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The table as Markdown: timings as ``CPU (wall)``, the final metric as ``IQM [low, high]``."""
    shown = []
    for r in rows:
        ok = r["status"] == "ok"
        shown.append(
            {
                "Scenario": r["scenario"],
                "Method": r["method"],
                "N": f"{r['n_agents']:,}",
                "L": f"{r['arena_size']:,.0f}",
                "seeds × T": f"{r['seeds']} × {r['steps']}",
                "controller ms/step, CPU (wall)": f"{_number(r.get('controller_ms_cpu'))} ({_number(r.get('controller_ms_wall'))})"
                if ok
                else "",
                "µs/agent, CPU": _number(r.get("per_agent_us_cpu")) if ok else "",
                "loop ms/step, CPU (wall)": f"{_number(r.get('loop_ms_cpu'))} ({_number(r.get('loop_ms_wall'))})"
                if ok
                else "",
                "memory MiB: held + step": f"{_cell(r, 'held_memory_mib', 0)} + {_cell(r, 'step_memory_mib', 0)}"
                if ok
                else "",
                "final, IQM [95% CI]": f"{_number(r.get('final_iqm'))} [{_number(r.get('final_low'))}, "
                f"{_number(r.get('final_high'))}]"
                if ok and r.get("final_iqm") is not None
                else "",
                "Δ vs start %": _cell(r, "change_pct", 1) if ok else "",
                "status": r["status"],
            }
        )
    return format_markdown_table(shown)


def write_tables(out: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """``table.md`` (:func:`markdown`) and ``table.csv`` (every column, full precision)."""
    atomic_write_text(out / "table.md", markdown(rows))
    write_table(out / "table.csv", rows, COLUMNS)


def figure(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Controller CPU time per step (top) and per agent (bottom) against N, log-log, one column per scenario."""
    labels = list(dict.fromkeys(r["scenario"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    colours = method_colours(methods)
    fig, axes = plt.subplots(2, len(labels), figsize=(4.2 * len(labels), 7.0), squeeze=False, sharex=True)
    for col, scenario in enumerate(labels):
        top, bottom = axes[0, col], axes[1, col]
        for method in methods:
            mine = [r for r in rows if r["scenario"] == scenario and r["method"] == method and r["status"] == "ok"]
            mine = [r for r in mine if r.get("controller_ms_cpu")]
            if not mine:
                continue
            n = [r["n_agents"] for r in mine]
            top.plot(n, [r["controller_ms_cpu"] for r in mine], "o-", color=colours[method], label=method)
            bottom.plot(n, [r["per_agent_us_cpu"] for r in mine], "o-", color=colours[method], label=method)
        measured = [r for r in rows if r["scenario"] == scenario and r.get("controller_ms_cpu")]
        sizes = sorted({r["n_agents"] for r in measured})
        if len(sizes) > 1:  # guides: cost ∝ N and ∝ N² from the smallest N's median, within the data's range
            values = [r["controller_ms_cpu"] for r in measured]
            base = float(np.median([r["controller_ms_cpu"] for r in measured if r["n_agents"] == sizes[0]]))
            grid = np.geomspace(sizes[0], sizes[-1], 50)
            top.plot(grid, base * grid / grid[0], ":", color="0.6", lw=1, label="∝ N")
            top.plot(grid, base * (grid / grid[0]) ** 2, "--", color="0.75", lw=1, label="∝ N²")
            top.set_ylim(min(values) / 2, max(values) * 3)
        for ax in (top, bottom):
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.25)
        top.set_title(scenario)
        top.set_ylabel("controller CPU ms per step")
        bottom.set_ylabel("controller CPU µs per agent-step")
        bottom.set_xlabel("N (arena grows as 100·√(N/10))")
    legend: dict[str, Any] = {}  # every method drawn in any column, once
    for ax in axes[0]:
        for handle, name in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(name, handle)
    if legend:  # a grid whose cells were all skipped draws empty axes and no legend
        ncol = min(len(legend), 4 * len(labels))
        fig.legend(list(legend.values()), list(legend), loc="lower center", ncol=ncol, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
