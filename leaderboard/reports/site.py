"""``spin-leaderboard site``: a static web leaderboard built from result folders.

``SITE/index.html`` opens from ``file://`` or any static host: its script and style sheet
are the two small hand-written files of ``leaderboard/site_assets`` (copied to
``SITE/assets``) and nothing is fetched from the network. Each ``--from`` folder becomes one
section: the command that made it, one table per scenario (``<table data-scenario=...>``,
one row per method, the paper's rows beside ours, numeric cells carrying ``data-value``,
headers ``<th data-sort>`` that sort when clicked), the IQM with its 95% interval, every PNG
of the folder, and links to its ``results.jsonl`` and CSVs, which are copied to
``SITE/data/<folder>/``.

Each table shows the columns a visitor comes for (:func:`key_columns`: the method, the
columns that tell its rows apart, the final metric, the IQM with its interval, a one-cell
safety summary, verification's flag) at every width down to a phone's; the other columns are
``class="extra"`` cells behind the table's "more columns" button.

A folder says which study it holds in ``study.json`` (written by every subcommand; see
:func:`leaderboard.storage.manifest.write_manifest`); an older folder is recognised by its figures.
"""

from __future__ import annotations

import csv
import datetime
import html
import math
import stat
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from leaderboard.evaluation.safety import SAFETY_COLUMNS
from leaderboard.evaluation.scenarios import ordered_scenarios, scenario_label, stress_columns
from leaderboard.reports import tables
from leaderboard.sandbox.factories import read_regular_file
from leaderboard.storage.files import atomic_write_bytes, atomic_write_text
from leaderboard.storage.manifest import MANIFEST, read_manifest
from leaderboard.storage.store import ResultStore, current_records

__all__ = ["SAFETY_SUMMARY", "STUDY_TITLES", "build_site", "detect_study", "key_columns"]

#: Section titles, in the order the sections appear.
STUDY_TITLES: dict[str, str] = {
    "run": "Table 1: every scenario at N = 10",
    "stress": "Table 2: crowded swarms",
    "robustness": "Robustness: observation noise and coordinate dropout (Figs 5-6)",
    "scaling": "Scaling with N (Fig 4)",
    "diagnostics": "Diagnostics over an episode (Fig 2)",
    "tensor-bench": "Tensor core: MPS contraction vs enumeration (Fig 3)",
    "latency": "Controller latency and memory",
    "verify": "Verification on fresh seeds",
    "ablation": "SPIN ablation: one stage removed at a time",
    "budget": "Training budget: final metric against training frames",
}
_SWEEP_TABLES = {
    "run": lambda records: tables.table1(records)[1],
    "stress": tables.stress_cells,
    "robustness": lambda records: tables.robustness_table(records)[1],
    "scaling": lambda records: tables.scaling_table(records)[1],
    "diagnostics": lambda records: tables.diagnostics_table(records)[1],
    "tensor-bench": lambda records: tables.tensor_table(records)[1],
}
# Studies whose own table.csv is their table (their rows are not one of the sweep tables).
_CSV_TABLES = {"latency": "latency.csv", "verify": "verify.csv", "ablation": "table.csv", "budget": "table.csv"}
# Figures that identify the study of a folder without a manifest.
_FIGURE_STUDY = {
    "table1.png": "run",
    "stress.png": "stress",
    "robustness_noise.png": "robustness",
    "scaling.png": "scaling",
    "tensor_bench.png": "tensor-bench",
    "diagnostics_": "diagnostics",
}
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
_LINKED = (".jsonl", ".csv", ".md", ".json")
#: The largest file of a results folder the site copies.
MAX_PUBLISHED_BYTES = 1 << 30


def detect_study(folder: str | Path) -> str:
    """The study of a result folder: from its manifest, else from its files.

    Raises:
        ValueError: if the folder holds no result of any study.
    """
    path = Path(folder)
    study = read_manifest(path).get("study")
    if study in STUDY_TITLES:
        return str(study)
    for name, kind in _FIGURE_STUDY.items():
        if any(p.name.startswith(name) for p in path.glob("*.png")):
            return kind
    for kind, name in _CSV_TABLES.items():
        if (path / name).is_file():
            return kind
    if (path / "results.jsonl").is_file():
        return "run"
    raise ValueError(f"--from {path} is invalid: expected a folder written by spin-leaderboard (results.jsonl, ...)")


def _number(text: str) -> Any:
    if text in ("", "True", "False"):
        return {"": None, "True": True, "False": False}[text]
    try:
        value = float(text)
    except ValueError:
        return text
    return int(value) if value.is_integer() and "." not in text and "e" not in text.lower() else value


def _read_csv(path: Path) -> list[dict[str, Any]]:
    with path.open(newline="") as handle:
        return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def _rows(study: str, folder: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The study's table rows and its episode records (empty for latency and verify)."""
    if study in _CSV_TABLES:
        path = folder / _CSV_TABLES[study]
        return (_read_csv(path) if path.is_file() else []), []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a corrupt line is the sweep's to report
        records = current_records(ResultStore(folder / "results.jsonl").load(strict=False).records)
    return (_SWEEP_TABLES[study](records) if records else []), records


def _publishable(folder: Path) -> list[Path]:
    """The folder's own result files: regular files, not symlinks, with a linked suffix or ``.png``.

    ``lstat`` decides, so a symlink (to ``/etc/passwd``, to a file of another folder) is never
    followed, and only the folder's direct entries are listed: nothing outside it is copied.
    """
    found = []
    for p in folder.iterdir():
        info = p.lstat()
        if stat.S_ISREG(info.st_mode) and p.suffix in (*_LINKED, ".png") and info.st_size <= MAX_PUBLISHED_BYTES:
            found.append(p)
    return sorted(found)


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


def _tables(study: str, rows: Sequence[Mapping[str, Any]]) -> str:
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


@dataclass(frozen=True)
class _Section:
    slug: str
    study: str
    html: str


def _title(study: str, slug: str, repeated: bool) -> str:
    """The section's title; the folder's name tells two sections of one study apart."""
    return f"{STUDY_TITLES[study]} ({slug})" if repeated else STUDY_TITLES[study]


def _section(folder: Path, slug: str, site: Path, repeated: bool) -> _Section:
    study = detect_study(folder)
    manifest = read_manifest(folder)
    rows, records = _rows(study, folder)
    data = site / "data" / slug
    data.mkdir(parents=True, exist_ok=True)
    files = _publishable(folder)
    for p in files:
        atomic_write_bytes(data / p.name, read_regular_file(p, MAX_PUBLISHED_BYTES, "site file"))
    links = " · ".join(
        f'<a href="data/{slug}/{html.escape(p.name)}">{html.escape(p.name)}</a>' for p in files if p.suffix in _LINKED
    )
    figures = "".join(
        f'<figure><img src="data/{slug}/{html.escape(p.name)}" alt="{html.escape(p.stem)}" loading="eager">'
        f"<figcaption>{html.escape(p.name)}</figcaption></figure>"
        for p in files
        if p.suffix == ".png"
    )
    command = " ".join(manifest.get("argv", [])) or f"(no {MANIFEST}: the command is not known)"
    revisions = sorted({str(r.get("git_revision")) for r in records if r.get("git_revision")})
    meta = [f"<code>{html.escape(command)}</code>", f"from <code>{html.escape(str(folder))}</code>"]
    if records:
        meta.append(f"{len(records)} episodes")
    if revisions:
        meta.append("revision " + ", ".join(f"<code>{html.escape(r)}</code>" for r in revisions))
    if manifest.get("written"):
        meta.append(f"written {html.escape(str(manifest['written']))}")
    body = (
        f'<section id="{slug}"><h2>{html.escape(_title(study, slug, repeated))}</h2>'
        f'<p class="meta">{" · ".join(meta)}</p><p class="meta">files: {links}</p>'
        + (_tables(study, rows) if rows else '<p class="note">no table: the folder holds no result</p>')
        + (f'<div class="figures">{figures}</div>' if figures else "")
        + "</section>"
    )
    return _Section(slug, study, body)


_NOTE = (
    "Final: mean ± population std over seeds. IQM: interquartile mean over seeds (the mean of the middle half) "
    "with its 95% stratified-bootstrap interval. Safety: the smallest distance between two agents over the "
    "episodes (sep., the Min. sep. column) and the share of agent-steps with a body overlapping another "
    "(overlap, Overlap frac.). Paper rows (shaded) are the SPIN paper's published numbers. "
    'Click a column header to sort; "more columns" shows the rest of a table.'
)


def build_site(folders: Sequence[str | Path], out: str | Path) -> Path:
    """Build the site of ``folders`` into ``out``; returns ``out/index.html``.

    Raises:
        ValueError: if a folder is missing or holds no result.
    """
    site = Path(out)
    paths = [Path(f) for f in folders]
    for p in paths:
        if not p.is_dir():
            raise ValueError(f"--from {p} is invalid: no such folder")
    (site / "assets").mkdir(parents=True, exist_ok=True)
    for name in ("leaderboard.js", "leaderboard.css"):
        (site / "assets" / name).write_bytes((resources.files("leaderboard") / "site_assets" / name).read_bytes())
    slugs: list[str] = []
    for p in paths:
        base = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in p.resolve().name) or "results"
        slug, i = base, 2
        while slug in slugs:
            slug, i = f"{base}-{i}", i + 1
        slugs.append(slug)
    studies = [detect_study(p) for p in paths]
    sections = [_section(p, s, site, studies.count(kind) > 1) for p, s, kind in zip(paths, slugs, studies, strict=True)]
    order = list(STUDY_TITLES)
    sections.sort(key=lambda s: order.index(s.study))
    nav = "".join(
        f'<li><a href="#{s.slug}">{html.escape(_title(s.study, s.slug, studies.count(s.study) > 1))}</a></li>'
        for s in sections
    )
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        "<title>spin-bench leaderboard</title>"
        '<link rel="stylesheet" href="assets/leaderboard.css">'
        # Without the script nothing could expand a table, so every column is shown.
        "<noscript><style>.table .extra { display: table-cell !important; } button.more { display: none; }"
        "</style></noscript>"
        '<script src="assets/leaderboard.js" defer></script></head><body>'
        "<header><h1>spin-bench leaderboard</h1>"
        f'<p class="meta">Built {when} by <code>spin-leaderboard site</code> from {len(paths)} result folder(s).</p>'
        f'<p class="note">{html.escape(_NOTE)}</p><nav><ul>{nav}</ul></nav></header>'
        f"<main>{''.join(s.html for s in sections)}</main></body></html>\n"
    )
    return atomic_write_text(site / "index.html", page)
