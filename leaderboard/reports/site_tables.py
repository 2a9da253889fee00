"""The web leaderboard's tables: which columns a visitor sees at every width, the cells, the HTML.

Every table keeps its headline columns (the method, the final metric, the IQMs with their
intervals, the safety summary, verification's flag, latency's and the tensor bench's timings)
and the columns that tell its rows apart on screen; the others carry ``class="extra"`` and
sit behind the table's "more columns" toggle (``site_assets/leaderboard.js``).
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from leaderboard.evaluation.safety import SAFETY_COLUMNS
from leaderboard.evaluation.scenarios import ordered_scenarios, scenario_label, stress_columns
from leaderboard.reports import tables

__all__ = ["SAFETY_SUMMARY", "key_columns", "tables_html"]

# Columns that identify a row rather than show a number (kept as row attributes), and their fallbacks.
_IDENTITY = ("Scenario", "scenario", "method", "coupling", "variant", "label")
_METHOD_COLUMNS = ("Method", "label", "method", "Variant")
# The headline numbers of each study's table, shown at every width: the final metric (``mean``
# in ablation and budget), the IQMs, verification's flag and verdicts, latency's and the tensor
# bench's timings.
_KEY_FIELDS = frozenset(
    {"final_mean", "mean", "iqm", "flagged", "versus_full", "p50_ms", "p99_ms", "peak_memory_bytes"}
    | {"mps_s_mean", "dense_s_mean", "speedup"}
)
# Columns that tell a table's rows apart, so shown at every width where they vary within it.
_ROW_FIELDS = frozenset({"N", "n_agents", "σ", "r", "noise_sigma", "dropout_rate", "Frames", "Clique size"})
#: Header of the derived safety cell: the smallest separation and the overlapping share.
SAFETY_SUMMARY = "Safety"
_EXTRA = ' class="extra"'
_SAFETY_TITLE = (
    "sep.: the smallest distance between two agents over the episodes (Min. sep.); "
    "overlap: the share of agent-steps with a body overlapping another (Overlap frac.)"
)


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else ""
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        if abs(value) >= 1000:
            return f"{value:,.0f}"
        return f"{value:.3f}" if abs(value) >= 0.01 or value == 0 else f"{value:.3g}"
    return "" if value is None else str(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _raw(value: Any) -> str:
    """The ``data-value`` of a number: its full-precision Python repr."""
    return repr(int(value)) if isinstance(value, (int, np.integer)) else repr(float(value))


def _columns(rows: Sequence[Mapping[str, Any]]) -> tuple[str, list[str]]:
    """The method column and the shown columns, in the rows' order."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    method = next((c for c in _METHOD_COLUMNS if c in keys), keys[0])
    hidden = set(_IDENTITY) | {method}
    shown = [
        k
        for k in keys
        if k not in hidden
        and not k.endswith(("_std", " std", "_ci_low", "_ci_high"))
        and any(r.get(k) is not None for r in rows)
    ]
    if "iqm" in shown and "final_mean" in shown:  # the two summaries of the task metric side by side
        shown.remove("iqm")
        shown.insert(shown.index("final_mean") + 1, "iqm")
    return method, shown


def key_columns(rows: Sequence[Mapping[str, Any]], shown: Sequence[str]) -> list[str]:
    """Of a table's ``shown`` columns, those kept on screen at every width, in table order.

    Args:
        rows: The table's rows.
        shown: Its columns after the method column (see :func:`_columns`).

    Returns:
        The headline columns (the final metric, every IQM, the flag, the timings), and the
        columns that tell the rows apart where their values differ (N, σ, frames, ...); every
        column where the table has none of the headline ones (a table this page does not know
        is shown whole rather than guessed at).
    """
    headline = [c for c in shown if c in _KEY_FIELDS or c.endswith("_iqm")]
    if not headline:
        return list(shown)
    varying = {c for c in shown if c in _ROW_FIELDS and len({str(r.get(c)) for r in rows}) > 1}
    return [c for c in shown if c in headline or c in varying]


def _safety_cell(row: Mapping[str, Any]) -> str:
    """The compact safety cell: the smallest separation and the overlapping share; sorts by the separation."""
    low: Any = row.get("min_separation_min")
    share: Any = row.get("overlap_fraction_mean")
    if not _is_number(low) or not math.isfinite(low):
        return '<td class="num" data-value=""></td>'
    parts = [f"sep. {_fmt(low)}"]
    if _is_number(share):
        parts.append(f"overlap {share:.1%}")
    # Each part is unbreakable: a narrow screen wraps the cell between them, never inside one.
    text = " · ".join(f"<span>{html.escape(p)}</span>" for p in parts)
    return f'<td class="num safety" data-value="{_raw(low)}">{text}</td>'


def _headers(study: str, group: str) -> dict[str, str]:
    """The command line's header of each record field a table of ``study`` shows (its mean: ``<field>_mean``)."""
    headers = {field: header for field, header in SAFETY_COLUMNS.items() if field != "min_separation"}
    headers |= {"label": "Method", "method": "Method", "n_agents": "N", "flagged": "Flag"}
    if study == "latency":  # the CSV's memory columns are bytes, the table's KiB: only the times share a name
        headers |= {"p50_ms": "p50 ms", "p99_ms": "p99 ms", "p50_cpu_ms": "p50 CPU ms"}
    if study == "run":
        headers.update(tables.TABLE1_HEADERS)
    elif study == "stress":
        try:
            headers.update((c.field, c.header) for c in stress_columns(group))
        except ValueError:
            pass  # a scenario not registered here keeps the field names
    return headers


def _header(column: str, keys: Sequence[str], headers: Mapping[str, str]) -> str:
    if column == "iqm" or column.endswith("_iqm"):
        interval = " [95% CI]" if f"{column}_ci_low" in keys else ""
        text = f"{column[: -len('iqm')].replace('_', ' ')}IQM{interval}".strip()
        return text[0].upper() + text[1:]  # "Fresh IQM [95% CI]", as verify's table
    field = column.removesuffix("_mean")
    if field in headers:
        return headers[field]
    # The tables' Min. sep. is the smallest separation over the episodes; the page also shows their mean.
    if column == "min_separation_min":
        return SAFETY_COLUMNS["min_separation"]
    if column == "min_separation_mean":
        return f"{SAFETY_COLUMNS['min_separation']} (mean)"
    return field.replace("_", " ")


def _cell(row: Mapping[str, Any], column: str, extra: bool) -> str:
    """One ``<td>``; ``extra``: a column behind the table's "more columns" button."""
    value = row.get(column)
    classes = ["num"] if _is_number(value) else []
    classes += ["extra"] if extra else []
    attrs = f' class="{" ".join(classes)}"' if classes else ""
    if value is None or value == "":
        return f'<td{attrs} data-value=""></td>'
    if not _is_number(value):
        return f'<td{attrs} data-value="{html.escape(str(value))}">{html.escape(_fmt(value))}</td>'
    # The value, its ± σ and its interval are unbreakable pieces: a narrow screen stacks them.
    parts = [_fmt(value)]
    stem = column.removesuffix("_mean")
    std = row.get(f"{stem}_std") if column.endswith("_mean") else row.get(f"{column} std")
    if _is_number(std):
        parts.append(f"± {_fmt(std)}")
    if column == "iqm" or column.endswith("_iqm"):
        low, high = row.get(f"{column}_ci_low"), row.get(f"{column}_ci_high")
        if _is_number(low) and _is_number(high):
            parts += [f"[{_fmt(low)},", f"{_fmt(high)}]"]
    text = " ".join(f"<span>{html.escape(p)}</span>" for p in parts)
    return f'<td{attrs} data-value="{_raw(value)}">{text}</td>'


def _table(group: str, rows: Sequence[Mapping[str, Any]], headers: Mapping[str, str]) -> str:
    method, shown = _columns(rows)
    key = set(key_columns(rows, shown))
    columns = [method, *shown]
    kinds = {
        c: "number" if all(_is_number(r.get(c)) for r in rows if r.get(c) is not None) else "text" for c in columns
    }
    keys = list(dict.fromkeys(k for r in rows for k in r))
    # The safety summary follows the last IQM (or the final metric) where the rows carry safety metrics.
    summary = any(_is_number(r.get("min_separation_min")) for r in rows)
    anchor = next((c for c in reversed(columns) if c == "iqm" or c.endswith("_iqm")), "final_mean")
    after = columns.index(anchor) + 1 if anchor in columns else len(columns)
    layout: list[str | None] = [*columns[:after], None, *columns[after:]] if summary else list(columns)

    def extra(c: str | None) -> bool:
        return c is not None and c != method and c not in key

    head = "".join(
        f'<th data-sort="number" scope="col" title="{html.escape(_SAFETY_TITLE)}">{SAFETY_SUMMARY}</th>'
        if c is None
        else f'<th data-sort="{kinds[c]}" scope="col"{_EXTRA if extra(c) else ""}>'
        f"{html.escape(_header(c, keys, headers))}</th>"
        for c in layout
    )
    body = []
    for r in rows:
        classes = [c for c, on in (("paper", r.get("Source") == "paper"), ("flagged", r.get("flagged") is True)) if on]
        attrs = f' class="{" ".join(classes)}"' if classes else ""
        attrs += f' data-method="{html.escape(str(r.get(method, "")))}"'
        cells = "".join(_safety_cell(r) if c is None else _cell(r, c, extra(c)) for c in layout)
        body.append(f"<tr{attrs}>{cells}</tr>")
    hidden = sum(extra(c) for c in layout)
    toggle = (
        f'<button type="button" class="more" aria-expanded="false" data-count="{hidden}">'
        f"more columns ({hidden})</button>"
        if hidden
        else ""
    )
    return (
        f'<div class="table">{toggle}<div class="scroll"><table data-scenario="{html.escape(group)}">'
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table></div></div>"
    )


def _group_title(study: str, group: str) -> str:
    if study == "tensor-bench":
        return f"clique state: {group}"
    try:
        return scenario_label(group)
    except ValueError:
        return group


def tables_html(study: str, rows: Sequence[Mapping[str, Any]]) -> str:
    """The HTML tables of a study's rows, one per scenario (per clique state for the tensor bench)."""
    key = "State" if study == "tensor-bench" else "scenario"
    groups = tables.group_records(rows, lambda r: str(r.get(key, "")))
    names = list(groups)
    if study != "tensor-bench":
        try:
            names = ordered_scenarios(names)
        except ValueError:
            pass  # a folder from a scenario not registered here keeps its own order
    return "".join(
        f"<h3>{html.escape(_group_title(study, g))}</h3>{_table(g, groups[g], _headers(study, g))}" for g in names
    )
