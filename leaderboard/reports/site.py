"""``spin-leaderboard site``: a static web leaderboard built from result folders.

``SITE/index.html`` opens from ``file://`` or any static host: its script and style sheet
are the two small hand-written files of ``leaderboard/site_assets`` (copied to
``SITE/assets``) and nothing is fetched from the network. Each ``--from`` folder becomes one
section: the command that made it, one table per scenario (``<table data-scenario=...>``,
one row per method, the paper's rows beside ours, numeric cells carrying ``data-value``,
headers ``<th data-sort>`` that sort when clicked), the IQM with its 95% interval, every PNG
of the folder, and links to its ``results.jsonl`` and CSVs, which are copied to
``SITE/data/<folder>/``.

Each table shows the columns a visitor comes for (:func:`~leaderboard.reports.site_tables.key_columns`: the method, the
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
import stat
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from leaderboard.reports import tables
from leaderboard.reports.site_tables import tables_html
from leaderboard.sandbox.factories import read_regular_file
from leaderboard.storage.files import atomic_write_bytes, atomic_write_text
from leaderboard.storage.manifest import MANIFEST, read_manifest
from leaderboard.storage.store import ResultStore, current_records

__all__ = ["STUDY_TITLES", "build_site", "detect_study"]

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
    "faults": "Faults: attrition, stuck actuators, byzantine positions, delay and link loss",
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
_CSV_TABLES = {name: "table.csv" for name in ("ablation", "budget", "faults")} | {
    "latency": "latency.csv",
    "verify": "verify.csv",
}
# Figures that identify the study of a folder without a manifest.
_FIGURE_STUDY = {
    "table1.png": "run",
    "stress.png": "stress",
    "robustness_noise.png": "robustness",
    "scaling.png": "scaling",
    "tensor_bench.png": "tensor-bench",
    "diagnostics_": "diagnostics",
}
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
        + (tables_html(study, rows) if rows else '<p class="note">no table: the folder holds no result</p>')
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
