"""``spin-leaderboard``: reproduce the paper's tables and figures, and score your own policy.

Subcommands (``run`` is the default): ``run`` (Table 1), ``stress`` (Table 2),
``robustness`` (Figs 5–6), ``scaling`` (Fig 4), ``tensor-bench`` (Fig 3) and
``diagnostics`` (Fig 2). Each writes into ``--out`` (default ``results/<subcommand>``):
``results.jsonl`` (one record per episode, appended as each finishes; a rerun of the same
command skips what is there), ``table.md``, ``table.csv``, ``summary.csv`` (every metric,
mean and std), ``probability_of_improvement.csv``, ``performance_profiles.csv``, PNG
figures and ``study.json`` (the command). ``site``, ``latency`` and ``verify``
(:mod:`leaderboard.cli_tools`) build the web leaderboard, measure controller cost and check
a submission on fresh seeds.

Exit status (:data:`EXIT_CODES`): 0 everything ran and was written; 1 some cells failed
(the others complete and are written); 2 bad arguments; 3 nothing was written (every cell
failed, nothing was left to run, or ``--out`` cannot be written); 4 ``--out`` is in use by
another run; 130 interrupted (a rerun resumes). ``--policy`` imports and runs the named
module's code; only then is the current directory put on ``sys.path``.
"""

from __future__ import annotations

import os

# Small matrices run fastest single-threaded, and parallel workers must not oversubscribe.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from leaderboard import cli_tools  # noqa: E402
from leaderboard.cli_parser import OWN_MODULES, SUBCOMMANDS, build_parser  # noqa: E402
from leaderboard.evaluation.starts import compare_with_recorded  # noqa: E402
from leaderboard.execution.parallel import SweepResult, run_sweep  # noqa: E402
from leaderboard.reports import figures, stats_report, tables  # noqa: E402
from leaderboard.reports.table_files import format_markdown_table, summarize, write_table  # noqa: E402
from leaderboard.sandbox.factories import is_third_party  # noqa: E402
from leaderboard.storage.files import FolderInUse, atomic_write_text, folder_lock  # noqa: E402
from leaderboard.storage.manifest import write_manifest  # noqa: E402
from leaderboard.storage.store import ResultStore  # noqa: E402
from leaderboard.studies import swarm  # noqa: E402
from leaderboard.studies.presets import preset_config  # noqa: E402
from leaderboard.studies.sweeps import build_plan  # noqa: E402
from leaderboard.studies.tensor_bench import run_tensor_bench  # noqa: E402

EXIT_OK, EXIT_FAILED_CELLS, EXIT_USAGE, EXIT_NOTHING_WRITTEN, EXIT_IN_USE, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130
EXIT_CODES = {
    EXIT_OK: "everything ran and was written",
    EXIT_FAILED_CELLS: "some cells failed; the others were written",
    EXIT_USAGE: "bad arguments",
    EXIT_NOTHING_WRITTEN: "nothing was written (every cell failed, none was left to run, or --out cannot be written)",
    EXIT_IN_USE: "--out is in use by another run",
    EXIT_INTERRUPTED: "interrupted; a rerun resumes",
}
#: Files a study derives from its records (removed when a rerun has no records to derive them from).
DERIVED_FILES = ("table.md", "table.csv", "summary.csv")
_TABLES = {
    "run": tables.table1,
    "stress": tables.stress_table,
    "robustness": tables.robustness_table,
    "scaling": tables.scaling_table,
    "diagnostics": tables.diagnostics_table,
}


def _config(args: argparse.Namespace) -> Any:
    d = preset_config(args.study, getattr(args, "preset", None))
    policies = tuple(args.policies) if args.policies else d.policies
    policies = tuple(dict.fromkeys(policies + tuple(args.policy)))
    seeds = d.seeds if args.seeds is None else tuple(range(args.first_seed, args.first_seed + args.seeds))
    if args.seeds is None and args.first_seed:
        seeds = tuple(s + args.first_seed for s in d.seeds)
    scenarios, steps = tuple(args.scenarios or d.scenarios), args.steps or d.steps
    if args.starts is not None:  # the set's scenarios, horizon and every trial, unless the flags say otherwise
        scenarios, steps = tuple(args.scenarios or args.starts.scenarios()), args.steps or args.starts.steps
        if args.seeds is None:
            seeds = tuple(range(args.first_seed, min(len(args.starts.trials(s)) or 1 for s in scenarios)))
    return replace(
        d,
        scenarios=scenarios,
        policies=policies,
        policies_explicit=bool(args.policies),
        seeds=seeds,
        n_agents=tuple(args.n or d.n_agents),
        steps=steps,
        noise=tuple(args.noise or d.noise),
        dropout=tuple(args.dropout or d.dropout),
        couplings=tuple(args.coupling or d.couplings),
        mapper=args.mapper,
        mappo_checkpoints=args.mappo_checkpoints,
        starts=args.starts,
        density=args.density or d.density,
        arena_size=args.arena_size,
    )


def _write_start_comparison(args: argparse.Namespace, records: list[dict[str, Any]], out: Path) -> list[str]:
    """With ``--starts``: per-trial finals beside the recorder's (``starts_comparison.md``/``.csv``); the names written."""
    starts = getattr(args, "starts", None)
    rows = [] if starts is None else compare_with_recorded(records, starts)
    if not rows:
        return []
    write_table(out / "starts_comparison.md", rows, float_digits=4)
    write_table(out / "starts_comparison.csv", rows)
    return ["starts_comparison.md", "starts_comparison.csv"]


def _write_outputs(out: Path, study: str, rows: tuple, records: list[dict[str, Any]], failures_md: str) -> str:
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


def _figures(study: str, records: list[dict[str, Any]], out: Path) -> list[Path]:
    if not records:
        return []
    if study == "run":
        return [figures.run_figure(records, out / "table1.png")]
    if study == "stress":
        return [
            figures.stress_figure(records, out / "stress.png"),
            figures.overlap_figure(records, out / "overlaps.png"),
        ]
    if study == "robustness":
        return [
            figures.noise_figure(records, out / "robustness_noise.png"),
            figures.dropout_figure(records, out / "robustness_dropout.png"),
        ]
    if study == "scaling":
        return [figures.scaling_figure(records, out / "scaling.png")]
    if study == "tensor-bench":
        return [figures.tensor_figure(records, out / "tensor_bench.png")]
    scenarios = list(dict.fromkeys(r["scenario"] for r in records))
    return [figures.diagnostics_figure(records, s, out / f"diagnostics_{s}.png") for s in scenarios]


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


def _sweep(args: argparse.Namespace, out: Path) -> tuple[list[dict[str, Any]], SweepResult | None]:
    if args.study == "tensor-bench":
        draws = tuple(range(args.seeds))
        return run_tensor_bench(
            ResultStore(out / "results.jsonl"),
            args.sizes,
            args.states,
            draws,
            args.repeats,
            progress=not args.no_progress,
        ), None
    plan = build_plan(args.study, _config(args))
    for note in plan.notes:
        print(note, file=sys.stderr)
    result = run_sweep(
        plan.specs,
        ResultStore(out / "results.jsonl"),
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        progress=not args.no_progress,
        desc=args.study,
        episode_timeout=args.episode_timeout,
        need_traces=args.study == "diagnostics",
    )
    # Appended, never replaced: the file keeps the failures of every run, each with its time.
    errors = ResultStore(out / "errors.jsonl")
    when = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    for failure in result.failures:
        errors.append({**failure.spec.key_fields(), "error": failure.message, "time": when})
    return result.records, result


def _policy_path(args: argparse.Namespace) -> None:
    """Put the current directory on ``sys.path`` only when a ``--policy module:factory`` needs it.

    Otherwise it is taken off (``python -m`` puts it there), unless spin-bench itself is
    imported from it, so that a stray ``torch.py`` in the current folder never runs.
    """
    names: list[str] = []
    for attr in ("policy", "policies", "references"):
        value = getattr(args, attr, None)
        names += [value] if isinstance(value, str) else list(value or [])
    names += [entry.partition("=")[2] for entry in getattr(args, "snapshot", None) or []]  # budget's FRAMES=m:f
    cwd = os.path.realpath(os.getcwd())
    if any(is_third_party(n) for n in names):
        if cwd not in [os.path.realpath(p or ".") for p in sys.path]:
            sys.path.insert(0, cwd)
        return
    project = os.path.realpath(Path(__file__).resolve().parents[1])
    if cwd != project:
        sys.path[:] = [p for p in sys.path if os.path.realpath(p or ".") != cwd]


def _remove_derived(out: Path) -> list[str]:
    """Delete the tables an earlier run left in ``out`` (they do not describe this run)."""
    removed = []
    for name in DERIVED_FILES:
        if (out / name).is_file():
            (out / name).unlink()
            removed.append(name)
    return removed


def _run_study(args: argparse.Namespace, argv: Sequence[str], out: Path) -> int:
    start = time.perf_counter()
    try:
        records, result = _sweep(args, out)
    except (ValueError, RuntimeError) as err:
        print(f"spin-leaderboard: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    table_fn = tables.tensor_table if args.study == "tensor-bench" else _TABLES[args.study]
    failures_md = _failures_section(result) if result else ""
    reused = result.reused if result else 0
    failed = len(result.failures) if result else 0
    unit = "cells" if args.study == "tensor-bench" else "episodes"
    if not records:
        removed = _remove_derived(out)
        print(failures_md, end="")
        print(
            f"\nno {unit} to tabulate ({failed} failed): no table was written"
            + (f"; removed the earlier run's {', '.join(removed)} from {out}" if removed else ""),
            file=sys.stderr,
        )
        return EXIT_NOTHING_WRITTEN
    text = _write_outputs(out, args.study, table_fn(records), records, failures_md)
    pngs = [] if args.no_figures else _figures(args.study, records, out)
    if args.study != "tensor-bench":
        pngs += stats_report.write_comparisons(records, out, figures=not args.no_figures)
    write_manifest(out, args.study, argv)
    print(text + failures_md, end="")
    if args.study == "run":
        print("\nPolicy Ent. is the entropy at the last step (the paper's); Δ ± σ over seeds (population std).")
    if getattr(args, "starts", None) is not None:
        print(f"Starts: the recorded set {args.starts.label!r}; seeds are its trial indices.")
    written = [*DERIVED_FILES, *_write_start_comparison(args, records, out), *(p.name for p in pngs)]
    written += ["errors.jsonl (appended)"] if failed else []
    print(
        f"\n{len(records)} {unit} ({reused} from an earlier run, {failed} failed) in "
        f"{time.perf_counter() - start:.1f} s; records in {out}/results.jsonl; wrote {', '.join(written)}"
    )
    return EXIT_FAILED_CELLS if failed else EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``spin-leaderboard`` and ``python -m leaderboard``; returns an :data:`EXIT_CODES` status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or (argv[0] not in SUBCOMMANDS and argv[0] not in ("-h", "--help")):
        argv = ["run", *argv]
    args = build_parser().parse_args(argv)
    _policy_path(args)
    if args.study in cli_tools.SUBCOMMANDS:
        return cli_tools.main(args, argv)
    if args.study in OWN_MODULES:
        return OWN_MODULES[args.study].main(args, argv)
    if args.study == "scaling" and args.preset == "swarm":
        return swarm.main(args, argv)
    out = args.out or Path("results") / args.study
    try:
        with folder_lock(out):
            # Fail now, not after the first episode, if the results file cannot be appended to.
            with open(out / "results.jsonl", "ab"):
                pass
            return _run_study(args, argv, out)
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


if __name__ == "__main__":
    sys.exit(main())
