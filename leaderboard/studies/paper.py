"""The paper's studies: Table 1 (``run``), Table 2 (``stress``), Figs 5–6 (``robustness``),
Fig 4 (``scaling``), Fig 2 (``diagnostics``) and Fig 3 (``tensor-bench``).

Each is a :class:`~leaderboard.studies.base.Study` of :data:`STUDIES`: its table and its
figures. :func:`run_sweep_study` and :func:`run_tensor_study` run one into a folder:
``results.jsonl`` (one record per episode, appended as each finishes; a rerun of the same
command skips what is there), ``table.md``, ``table.csv``, ``summary.csv`` (every metric,
mean and std), ``probability_of_improvement.csv``, ``performance_profiles.csv``, PNG
figures and ``study.json`` (the command). Both return an exit status of
:data:`~leaderboard.studies.base.EXIT_CODES`.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from leaderboard.evaluation.starts import StartSet, compare_with_recorded
from leaderboard.execution.parallel import SweepResult, run_sweep
from leaderboard.reports import figures, stats_report, tables
from leaderboard.reports.table_files import format_markdown_table, summarize, write_table
from leaderboard.storage.files import FolderInUse, atomic_write_text, folder_lock
from leaderboard.storage.manifest import write_manifest
from leaderboard.storage.store import ResultStore, current_records
from leaderboard.studies.base import (
    EXIT_FAILED_CELLS,
    EXIT_IN_USE,
    EXIT_INTERRUPTED,
    EXIT_NOTHING_WRITTEN,
    EXIT_OK,
    EXIT_USAGE,
    Records,
    RunOptions,
    Tables,
)
from leaderboard.studies.sweeps import Plan, SweepConfig, build_plan
from leaderboard.studies.tensor_bench import run_tensor_bench

__all__ = ["DERIVED_FILES", "STUDIES", "PaperStudy", "run_plan_study", "run_sweep_study", "run_tensor_study"]

#: Files a study derives from its records (removed when a rerun has no records to derive them from).
DERIVED_FILES = ("table.md", "table.csv", "summary.csv")


@dataclass(frozen=True)
class PaperStudy:
    """One of the paper's studies (:class:`~leaderboard.studies.base.Study`).

    Attributes:
        name: The subcommand.
        table: Its table from its records.
        draw: Its figures from its records into a folder.
        unit: What a record is.
        traces: Whether its records keep the per-step traces (the diagnostics' panels).
        comparisons: Whether it writes the probability of improvement and the performance profiles.
        note: A line printed under its table.
    """

    name: str
    table: Callable[[Records], Tables]
    draw: Callable[[Records, Path], list[Path]]
    unit: str = "episodes"
    traces: bool = False
    comparisons: bool = True
    note: str = ""

    def tables(self, records: Records) -> Tables:
        return self.table(records)

    def figures(self, records: Records, out: Path) -> list[Path]:
        return self.draw(records, out) if records else []


def _diagnostics_figures(records: Records, out: Path) -> list[Path]:
    scenarios = list(dict.fromkeys(r["scenario"] for r in records))
    return [figures.diagnostics_figure(records, s, out / f"diagnostics_{s}.png") for s in scenarios]


#: The paper's studies by subcommand.
STUDIES: dict[str, PaperStudy] = {
    s.name: s
    for s in (
        PaperStudy(
            "run",
            tables.table1,
            lambda r, out: [figures.run_figure(r, out / "table1.png")],
            note="\nPolicy Ent. is the entropy at the last step (the paper's); Δ ± σ over seeds (population std).",
        ),
        PaperStudy(
            "stress",
            tables.stress_table,
            lambda r, out: [
                figures.stress_figure(r, out / "stress.png"),
                figures.overlap_figure(r, out / "overlaps.png"),
            ],
        ),
        PaperStudy(
            "robustness",
            tables.robustness_table,
            lambda r, out: [
                figures.noise_figure(r, out / "robustness_noise.png"),
                figures.dropout_figure(r, out / "robustness_dropout.png"),
            ],
        ),
        PaperStudy("scaling", tables.scaling_table, lambda r, out: [figures.scaling_figure(r, out / "scaling.png")]),
        PaperStudy(
            "tensor-bench",
            tables.tensor_table,
            lambda r, out: [figures.tensor_figure(r, out / "tensor_bench.png")],
            unit="cells",
            comparisons=False,
        ),
        PaperStudy("diagnostics", tables.diagnostics_table, _diagnostics_figures, traces=True),
    )
}


def _write_start_comparison(starts: StartSet | None, records: list[dict[str, Any]], out: Path) -> list[str]:
    """With ``--starts``: per-trial finals beside the recorder's (``starts_comparison.md``/``.csv``); the names written."""
    rows = [] if starts is None else compare_with_recorded(records, starts)
    if not rows:
        return []
    write_table(out / "starts_comparison.md", rows, float_digits=4)
    write_table(out / "starts_comparison.csv", rows)
    return ["starts_comparison.md", "starts_comparison.csv"]


def _write_outputs(out: Path, rows: Tables, records: list[dict[str, Any]], failures_md: str) -> str:
    """Write table.md, table.csv and summary.csv (:data:`DERIVED_FILES`); return the Markdown table."""
    md_rows, csv_rows, columns = rows
    text = format_markdown_table(md_rows, columns)
    atomic_write_text(out / "table.md", text + failures_md)
    write_table(out / "table.csv", csv_rows)
    flat = [
        {k: v for k, v in r.items() if not isinstance(v, (dict, list))}
        | {f"timing_{k}": v for k, v in r.get("timing", {}).items()}
        for r in records
    ]
    write_table(out / "summary.csv", summarize(flat))
    return text


def _failures_section(result: SweepResult) -> str:
    if not result.failures:
        return ""
    lines = ["", "Failed cells (rerun the command to retry them):", ""]
    grouped: dict[tuple[str, str], int] = {}
    for f in result.failures:
        grouped[(tables.label(f.spec.key_fields()), f.message)] = (
            grouped.get((tables.label(f.spec.key_fields()), f.message), 0) + 1
        )
    lines += [f"- {policy}: {count} episode(s): {message}" for (policy, message), count in grouped.items()]
    return "\n".join(lines) + "\n"


def _remove_derived(out: Path) -> list[str]:
    """Delete the tables an earlier run left in ``out`` (they do not describe this run)."""
    removed = []
    for name in DERIVED_FILES:
        if (out / name).is_file():
            (out / name).unlink()
            removed.append(name)
    return removed


def _in_folder(out: Path, body: Callable[[], int]) -> int:
    """Run ``body`` holding ``out``'s lock; the exit status of a folder in use, an interruption or a failed write."""
    try:
        with folder_lock(out):
            # Fail now, not after the first episode, if the results file cannot be appended to.
            with open(out / "results.jsonl", "ab"):
                pass
            return body()
    except FolderInUse as err:
        print(f"spin-leaderboard: error: --out {err}", file=sys.stderr)
        return EXIT_IN_USE
    except KeyboardInterrupt:
        print(
            f"\nspin-leaderboard: interrupted; the finished episodes are in {out}/results.jsonl and a rerun of the "
            "same command resumes",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except OSError as err:
        where = f" {err.filename}" if err.filename else ""
        print(f"spin-leaderboard: error: cannot write to --out {out}:{where}: {err.strerror or err}", file=sys.stderr)
        return EXIT_NOTHING_WRITTEN


def _sweep(study: PaperStudy, plan: Plan, out: Path, options: RunOptions) -> SweepResult:
    for note in plan.notes:
        print(note, file=sys.stderr)
    result = run_sweep(
        plan.specs,
        ResultStore(out / "results.jsonl"),
        workers=options.workers,
        backend=options.backend,
        address=options.address,
        progress=options.progress,
        desc=study.name,
        episode_timeout=options.episode_timeout,
        need_traces=study.traces,
        policy_limits=options.policy_limits,
    )
    # Appended, never replaced: the file keeps the failures of every run, each with its time.
    errors = ResultStore(out / "errors.jsonl")
    when = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    for failure in result.failures:
        errors.append({**failure.spec.key_fields(), "error": failure.message, "time": when})
    return result


def _finish(
    study: PaperStudy,
    run: Callable[[], tuple[list[dict[str, Any]], SweepResult | None]],
    out: Path,
    argv: Sequence[str],
    options: RunOptions,
    starts: StartSet | None = None,
) -> int:
    """Run the cells, then write the study's tables, figures and manifest, and print its summary."""
    start = time.perf_counter()
    try:
        records, result = run()
    except (ValueError, RuntimeError) as err:
        print(f"spin-leaderboard: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    records = current_records(records)  # the selection the site shows too
    failures_md = _failures_section(result) if result else ""
    reused = result.reused if result else 0
    failed = len(result.failures) if result else 0
    if not records:
        removed = _remove_derived(out)
        print(failures_md, end="")
        print(
            f"\nno {study.unit} to tabulate ({failed} failed): no table was written"
            + (f"; removed the earlier run's {', '.join(removed)} from {out}" if removed else ""),
            file=sys.stderr,
        )
        return EXIT_NOTHING_WRITTEN
    text = _write_outputs(out, study.tables(records), records, failures_md)
    pngs = study.figures(records, out) if options.figures else []
    if study.comparisons:
        pngs += stats_report.write_comparisons(records, out, figures=options.figures)
    write_manifest(out, study.name, argv, limits=options.policy_limits)
    print(text + failures_md, end="")
    if study.note:
        print(study.note)
    if starts is not None:
        print(f"Starts: the recorded set {starts.label!r}; seeds are its trial indices.")
    written = [*DERIVED_FILES, *_write_start_comparison(starts, records, out), *(p.name for p in pngs)]
    written += ["errors.jsonl (appended)"] if failed else []
    print(
        f"\n{len(records)} {study.unit} ({reused} from an earlier run, {failed} failed) in "
        f"{time.perf_counter() - start:.1f} s; records in {out}/results.jsonl; wrote {', '.join(written)}"
    )
    return EXIT_FAILED_CELLS if failed else EXIT_OK


def run_sweep_study(name: str, cfg: SweepConfig, out: Path, argv: Sequence[str], options: RunOptions) -> int:
    """Run the paper's study ``name`` (not ``tensor-bench``) on the grid ``cfg`` into ``out``; an exit status.

    Args:
        argv: The command line, for the folder's ``study.json``.
    """
    return run_plan_study(STUDIES[name], lambda: build_plan(name, cfg), out, argv, options, cfg.starts)


def run_plan_study(
    study: PaperStudy,
    plan: Callable[[], Plan],
    out: Path,
    argv: Sequence[str],
    options: RunOptions,
    starts: StartSet | None = None,
) -> int:
    """Run the episodes of ``plan()`` (a study's plan, built once ``out`` is locked) into ``out``; an exit status.

    A bad plan (``ValueError``) is a usage error. The records, tables, figures and manifest are
    those of every sweep (this module's docstring).
    """

    def run() -> tuple[list[dict[str, Any]], SweepResult]:
        result = _sweep(study, plan(), out, options)
        return result.records, result

    return _in_folder(out, lambda: _finish(study, run, out, argv, options, starts))


def run_tensor_study(
    sizes: Sequence[int],
    states: Sequence[str],
    draws: Sequence[int],
    repeats: int,
    out: Path,
    argv: Sequence[str],
    options: RunOptions,
) -> int:
    """Run Fig. 3's tensor benchmark (:func:`~leaderboard.studies.tensor_bench.run_tensor_bench`) into ``out``."""

    def run() -> tuple[list[dict[str, Any]], None]:
        store = ResultStore(out / "results.jsonl")
        return run_tensor_bench(store, sizes, states, draws, repeats, progress=options.progress), None

    return _in_folder(out, lambda: _finish(STUDIES["tensor-bench"], run, out, argv, options))
