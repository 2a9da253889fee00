"""The ``budget`` subcommand of ``spin-leaderboard``: flags, the figure and the handler.

:mod:`leaderboard.cli` adds these to its parser and hands them their parsed arguments. Writes
into ``--out`` (default ``results/budget``) ``results.jsonl`` (one record per episode,
resumable like every study), ``table.md``, ``table.csv``, ``budget.png`` and ``study.json``.
Exit status as for the studies: 0; 1 some cells failed; 2 bad arguments; 3 nothing written;
4 ``--out`` in use; 130 interrupted.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from leaderboard.argtypes import arg_type, positive_float, positive_int
from leaderboard.evaluation.scenarios import metric_axis_label, ordered_scenarios, resolve, scenario_label
from leaderboard.execution.parallel import DEFAULT_EPISODE_TIMEOUT, run_sweep
from leaderboard.reports.figures import method_colours
from leaderboard.reports.table_files import write_study_tables
from leaderboard.sandbox.factories import validate_policy_name
from leaderboard.stats import iqm_interval
from leaderboard.storage.files import FolderInUse, folder_lock
from leaderboard.storage.manifest import write_manifest
from leaderboard.storage.store import ResultStore
from leaderboard.studies.budget import (
    DEFAULT_REFERENCES,
    BudgetConfig,
    Snapshot,
    budget_cells,
    budget_plan,
    budget_table,
    parse_snapshot,
    snapshots_from_folder,
)
from leaderboard.studies.sweeps import ALL_SCENARIOS

__all__ = ["DESCRIPTION", "PRESET_SEEDS", "add_arguments", "budget_figure", "config_from_args", "main"]

DESCRIPTION = (
    "a trainer's final task metric against its training frames (snapshot checkpoints or module:factory "
    "entries), with SPIN, APF, CBBA and Lloyd as reference lines: IQM and 95% intervals per scenario"
)
#: ``--preset``: seeds per point. ``default`` is the leaderboard's five; ``full`` 30.
PRESET_SEEDS: Mapping[str, int] = {"quick": 2, "default": 5, "full": 30}
# Status codes of leaderboard.cli.EXIT_CODES (not imported: the CLI imports this module).
_OK, _FAILED, _USAGE, _NOTHING, _IN_USE, _INTERRUPTED = 0, 1, 2, 3, 4, 130


def budget_figure(records: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """One panel per scenario: each curve's IQM and 95% band against training frames, each reference as a line.

    Args:
        records: The budget study's records.
        path: Destination PNG.

    Returns:
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = budget_cells(records)
    scenarios = ordered_scenarios(set(cells.curves) | set(cells.references))
    names = list(dict.fromkeys(itertools.chain.from_iterable(cells.curves.get(s, {}) for s in scenarios)))
    refs = list(dict.fromkeys(itertools.chain.from_iterable(cells.references.get(s, {}) for s in scenarios)))
    colours = method_colours(names + refs)
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.4 * len(scenarios), 3.6), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        span: list[float] = []
        for name, curve in cells.curves.get(scenario, {}).items():
            frames = sorted(curve)
            est = [iqm_interval(curve[f]) for f in frames]
            colour = colours[name]
            ax.plot(frames, [e.point for e in est], "o-", color=colour, ms=4, label=f"{name} (IQM, 95% CI)")
            ax.fill_between(frames, [e.low for e in est], [e.high for e in est], color=colour, alpha=0.2, lw=0)
            span += frames
        lo, hi = (min(span), max(span)) if span else (0.0, 1.0)
        for name, scores in cells.references.get(scenario, {}).items():
            line = iqm_interval(scores)
            ax.axhline(line.point, color=colours[name], lw=1.2, ls="--", label=name)
            ax.axhspan(line.low, line.high, color=colours[name], alpha=0.1, lw=0)
        ax.set_xlim(lo - 0.03 * (hi - lo or 1.0), hi + 0.03 * (hi - lo or 1.0))
        ax.set_title(scenario_label(scenario), fontsize=10)
        ax.set_xlabel("training frames", fontsize=9)
        ax.set_ylabel(f"final {metric_axis_label(scenario)}", fontsize=9)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(3, 3))
        ax.tick_params(labelsize=8)
    handles: dict[str, Any] = {}
    for ax in axes[0]:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(text, handle)
    ncol = min(len(handles), 3 * len(scenarios))
    rows = -(-len(handles) // max(ncol, 1))
    fig.legend(handles.values(), handles.keys(), loc="lower center", ncol=ncol, fontsize=8)
    fig.tight_layout(rect=(0, 0.02 + 0.055 * rows, 1, 1))
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``spin-leaderboard budget``."""
    g = p.add_argument_group("what to score")
    g.add_argument(
        "--runs",
        nargs="+",
        type=Path,
        default=[],
        metavar="DIR",
        help="MAPPO run folders (spin-mappo-train --snapshots K: DIR/snapshots/frames_*.pt) or folders of MAPPO "
        "policy checkpoints; each file's scenario, N and frames are read from it",
    )
    g.add_argument(
        "--snapshot",
        action="append",
        default=[],
        metavar="FRAMES=MODULE:FACTORY",
        help="a snapshot of any trainer as an importable factory(env) -> policy, scored on every --scenarios; "
        "repeatable, one per point of the curve (imports and runs that module's code)",
    )
    g.add_argument(
        "--label",
        default=None,
        metavar="NAME",
        help="the curve's name in the table and figure (default: MAPPO for --runs, the module for --snapshot)",
    )
    g.add_argument(
        "--references",
        nargs="+",
        type=arg_type(validate_policy_name),
        default=list(DEFAULT_REFERENCES),
        metavar="P",
        help=f"policies drawn as horizontal lines (default: {' '.join(DEFAULT_REFERENCES)})",
    )
    g.add_argument("--scenarios", nargs="+", metavar="S", help="scenarios to score (default: those of the snapshots)")
    g.add_argument(
        "--preset",
        choices=sorted(PRESET_SEEDS),
        default="default",
        help="seeds per point: "
        + ", ".join(f"{k} {v}" for k, v in PRESET_SEEDS.items())
        + " (default: default, the leaderboard's seeds 0-4)",
    )
    g.add_argument(
        "--seeds", type=arg_type(positive_int), metavar="K", help="seeds S ... S+K-1 instead of the preset's"
    )
    g.add_argument("--first-seed", type=int, default=0, metavar="S", help="first seed (default: 0)")
    g.add_argument(
        "--n",
        type=arg_type(positive_int),
        default=10,
        metavar="N",
        help="swarm size (default: 10, the shipped MAPPO's)",
    )
    g.add_argument("--steps", type=arg_type(positive_int), default=120, metavar="T", help="horizon (default: 120)")
    h = p.add_argument_group("how to run")
    h.add_argument(
        "--workers", type=arg_type(positive_int), default=1, metavar="W", help="worker processes (default: 1)"
    )
    h.add_argument(
        "--episode-timeout",
        type=arg_type(positive_float),
        default=DEFAULT_EPISODE_TIMEOUT,
        metavar="SECONDS",
        help=f"fail an episode that takes longer (default: {DEFAULT_EPISODE_TIMEOUT:g})",
    )
    h.add_argument("--out", type=Path, default=Path("results/budget"), metavar="DIR", help="output folder")
    h.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    h.add_argument("--no-figures", action="store_true", help="write the tables only")


def config_from_args(args: argparse.Namespace) -> BudgetConfig:
    """The study's config from the flags.

    Raises:
        ValueError: for no snapshots, a bad ``--snapshot`` entry, a folder without
            checkpoints, or a swarm size the checkpoints were not trained at.
    """
    snapshots: list[Snapshot] = []
    for folder in args.runs:
        snapshots += snapshots_from_folder(folder, args.label or "MAPPO")
    for entry in args.snapshot:
        module = entry.partition("=")[2].partition(":")[0].strip()
        snapshots.append(parse_snapshot(entry, args.label or module or "snapshots"))
    if not snapshots:
        raise ValueError("no snapshots: give --runs DIR [DIR ...] and/or --snapshot FRAMES=module:factory")
    if args.scenarios:
        scenarios = tuple(resolve(s).name for s in args.scenarios)
    elif all(s.scenario is not None for s in snapshots):
        scenarios = tuple(ordered_scenarios({str(s.scenario) for s in snapshots}))
    else:
        scenarios = ALL_SCENARIOS  # a factory's snapshots run on every scenario
    count = args.seeds or PRESET_SEEDS[args.preset]
    return BudgetConfig(
        snapshots=tuple(snapshots),
        scenarios=scenarios,
        references=tuple(args.references),
        seeds=tuple(range(args.first_seed, args.first_seed + count)),
        n_agents=args.n,
        steps=args.steps,
    )


def _run(args: argparse.Namespace, argv: Sequence[str], cfg: BudgetConfig, out: Path) -> int:
    start = time.perf_counter()
    result = run_sweep(
        budget_plan(cfg),
        ResultStore(out / "results.jsonl"),
        workers=args.workers,
        progress=not args.no_progress,
        desc="budget",
        episode_timeout=args.episode_timeout,
    )
    errors = ResultStore(out / "errors.jsonl")
    when = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    for failure in result.failures:
        errors.append({**failure.spec.key_fields(), "error": failure.message, "time": when})
        print(f"error: {failure.spec.scenario} {failure.spec.variant or failure.spec.policy}: {failure.message}",
              file=sys.stderr)  # fmt: skip
    if not result.records:
        print("no episodes to tabulate: no table was written", file=sys.stderr)
        return _NOTHING
    text = write_study_tables(out, *budget_table(result.records))
    written = ["table.md", "table.csv"]
    if not args.no_figures:
        written.append(budget_figure(result.records, out / "budget.png").name)
    write_manifest(out, "budget", argv, wall_s=round(time.perf_counter() - start, 1))
    print(text)
    print(
        f"\n{len(result.records)} episodes ({result.reused} from an earlier run, {len(result.failures)} failed) in "
        f"{time.perf_counter() - start:.1f} s; records in {out}/results.jsonl; wrote {', '.join(written)}"
    )
    return _FAILED if result.failures else _OK


def main(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """Run the budget study into ``--out``; an exit status of ``leaderboard.cli.EXIT_CODES``."""
    try:
        cfg = config_from_args(args)
    except ValueError as err:
        print(f"spin-leaderboard: error: {err}", file=sys.stderr)
        return _USAGE
    out = args.out
    try:
        with folder_lock(out):
            return _run(args, argv, cfg, out)
    except FolderInUse as err:
        print(f"spin-leaderboard: error: --out {err}", file=sys.stderr)
        return _IN_USE
    except KeyboardInterrupt:
        print(f"\nspin-leaderboard: interrupted; a rerun of the same command resumes from {out}", file=sys.stderr)
        return _INTERRUPTED
