"""Summaries of result records and the table files written from them.

Tables (``table.md``, ``table.csv``, ``summary.csv``) are derived from the records of
:mod:`leaderboard.storage.store` and replaced atomically; :func:`load_paper_table` reads the paper's
own tables from the package data.
"""

from __future__ import annotations

import csv
import io
import numbers
import os
from collections.abc import Iterable, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from leaderboard.storage.files import atomic_write_text
from leaderboard.storage.store import DEFAULT_GROUP_BY, KEY_DEFAULTS, KEY_FIELDS

__all__ = [
    "format_csv_table", "format_markdown_table", "load_paper_table", "summarize", "write_study_tables", "write_table",
]  # fmt: skip


# ----------------------------------------------------------------------------- summaries


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def summarize(
    records: Iterable[Mapping[str, Any]],
    group_by: Sequence[str] = DEFAULT_GROUP_BY,
    metrics: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """Mean and population standard deviation (``ddof=0``) of each metric over each group.

    Args:
        records: result records.
        group_by: fields that define a group (absent optional key fields take their
            defaults, others ``None``).
        metrics: fields to aggregate; by default every numeric field of the group's records
            that is not a key field, in order of first appearance. A record without a metric
            does not count towards that metric.

    Returns:
        One row per group, in order of first appearance: the ``group_by`` fields,
        ``n_seeds`` (records in the group), and ``{metric}_mean``, ``{metric}_std`` (``None``
        where no record has the metric).
    """
    fields = tuple(group_by)
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for record in records:
        key = tuple(record.get(f, KEY_DEFAULTS.get(f)) for f in fields)
        groups.setdefault(key, []).append(record)
    excluded = set(KEY_FIELDS) | set(fields)
    rows: list[dict[str, Any]] = []
    for key, members in groups.items():
        names = list(metrics) if metrics is not None else list(dict.fromkeys(
            k for r in members for k, v in r.items() if k not in excluded and _is_number(v)
        ))  # fmt: skip
        row: dict[str, Any] = dict(zip(fields, key, strict=True))
        row["n_seeds"] = len(members)
        for name in names:
            values = np.array([float(r[name]) for r in members if _is_number(r.get(name))])
            empty = values.size == 0
            row[f"{name}_mean"] = None if empty else float(values.mean())
            row[f"{name}_std"] = None if empty else float(values.std(ddof=0))
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------- tables


def _columns(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None) -> list[str]:
    return list(columns) if columns is not None else list(dict.fromkeys(k for r in rows for k in r))


def format_markdown_table(
    rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None, float_digits: int = 3
) -> str:
    """A GitHub-flavoured Markdown table; numeric columns are right-aligned.

    Args:
        rows: one mapping per row; a missing or ``None`` value is an empty cell.
        columns: column order (default: every key, in order of first appearance).
        float_digits: decimals shown for floats.
    """
    cols = _columns(rows, columns)

    def cell(value: Any) -> str:
        if value is None:
            return ""
        if isinstance(value, float):
            return f"{value:.{float_digits}f}"
        return str(value).replace("|", "\\|").replace("\n", " ")

    def numeric(col: str) -> bool:
        values = [r.get(col) for r in rows if r.get(col) is not None]
        return bool(values) and all(_is_number(v) for v in values)

    lines = ["| " + " | ".join(cols) + " |"]
    lines.append("|" + "|".join("---:" if numeric(c) else "---" for c in cols) + "|")
    lines += ["| " + " | ".join(cell(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def format_csv_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    """A CSV table with full-precision numbers (``repr``), ``"\\n"`` line endings.

    Args:
        rows: one mapping per row; a missing or ``None`` value is an empty field.
        columns: column order (default: every key, in order of first appearance).
    """
    cols = _columns(rows, columns)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(cols)
    for r in rows:
        writer.writerow(["" if r.get(c) is None else r.get(c) for c in cols])
    return buffer.getvalue()


def write_table(
    path: str | os.PathLike[str],
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[str] | None = None,
    float_digits: int = 3,
) -> Path:
    """Writes ``rows`` atomically as Markdown (``.md``) or CSV (``.csv``), by suffix.

    Args:
        path: destination, ending in ``.md`` or ``.csv``.
        rows: one mapping per row.
        columns: column order (default: every key, in order of first appearance).
        float_digits: decimals shown for floats in Markdown (CSV keeps full precision).

    Returns:
        The destination as a ``Path``.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix == ".md":
        text = format_markdown_table(rows, columns, float_digits)
    elif suffix == ".csv":
        text = format_csv_table(rows, columns)
    else:
        raise ValueError(f"path must end in '.md' or '.csv', got {str(target)!r}")
    return atomic_write_text(target, text)


def write_study_tables(
    out: str | os.PathLike[str],
    markdown_rows: Sequence[Mapping[str, Any]],
    csv_rows: Sequence[Mapping[str, Any]],
    columns: Sequence[str],
) -> str:
    """Write a study's ``table.md`` (``markdown_rows`` in ``columns``) and ``table.csv``
    (``csv_rows``, full precision) atomically into ``out``; returns the Markdown text."""
    text = format_markdown_table(markdown_rows, columns)
    atomic_write_text(Path(out) / "table.md", text)
    write_table(Path(out) / "table.csv", csv_rows)
    return text


def _number_or_text(value: str) -> float | str:
    try:
        return float(value)
    except ValueError:
        return value


def load_paper_table(name: Literal["table1", "table2"]) -> list[dict[str, Any]]:
    """The paper's Table 1 (N = 10) or Table 2 (N = 25…100), from the package data.

    Args:
        name: ``"table1"`` or ``"table2"``.

    Returns:
        One dict per CSV row, with the CSV's columns; numeric fields as ``float`` (also
        ``n_agents``), the others as ``str``.
    """
    if name not in ("table1", "table2"):
        raise ValueError(f"name must be 'table1' or 'table2', got {name!r}")
    text = (resources.files("leaderboard") / "data" / f"paper_{name}.csv").read_text("utf-8")
    rows = []
    for raw in csv.DictReader(io.StringIO(text)):
        rows.append({column: _number_or_text(value) for column, value in raw.items()})
    return rows
