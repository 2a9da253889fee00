"""``spin-leaderboard ablation``: SPIN with one stage removed at a time (:mod:`leaderboard.studies.ablation`).

Exit status as the studies': 0; 1 some cells failed; 2 bad arguments; 3 nothing written.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from leaderboard.argtypes import arg_type, positive_int
from leaderboard.cli.base import SubCommand, usage_error
from leaderboard.evaluation.arena import arena_flags
from leaderboard.evaluation.scenarios import resolve
from leaderboard.execution.parallel import run_sweep
from leaderboard.reports.table_files import write_study_tables
from leaderboard.storage.files import folder_lock
from leaderboard.storage.manifest import write_manifest
from leaderboard.storage.store import ResultStore
from leaderboard.studies.ablation import (
    PRESETS,
    VARIANTS,
    AblationConfig,
    ablation_figure,
    ablation_plan,
    ablation_table,
)

__all__ = ["Ablation", "config_from_args"]


def config_from_args(args: argparse.Namespace) -> AblationConfig:
    """The preset, with the flags given on top of it."""
    cfg = PRESETS[args.preset]
    changes: dict[str, Any] = {}
    if args.scenarios:
        changes["scenarios"] = tuple(resolve(s).name for s in args.scenarios)
    if args.n:  # --n, --seeds and --steps are integers >= 1 (argparse checks them)
        changes["n_agents"] = tuple(args.n)
    if args.seeds is not None:
        changes["seeds"] = tuple(range(args.seeds))
        changes["interference_seeds"] = None
    if args.steps is not None:
        changes["steps"] = args.steps
    if args.variants:
        changes["variants"] = tuple(args.variants)
    if args.density or args.arena_size is not None:
        changes["density"], changes["arena_size"] = args.density or "fixed", args.arena_size
    return replace(cfg, **changes)


class Ablation(SubCommand):
    """The ablation's grid and variants; its records, table and figure."""

    name = "ablation"
    help = (
        "SPIN with one stage removed or neutralised at a time (and in interference mode, and with the trained mapper): "
        "IQM of the final metric with 95% intervals per scenario and N"
    )

    def add_args(self, parser: argparse.ArgumentParser) -> None:
        p = parser
        p.add_argument(
            "--preset", choices=sorted(PRESETS), default="default", help="the grid (default: default; see docs/spin.md)"
        )
        p.add_argument("--scenarios", nargs="+", metavar="S", help="scenario names (default: the preset's)")
        p.add_argument(
            "--n", nargs="+", type=arg_type(positive_int), metavar="N", help="swarm sizes (default: the preset's)"
        )
        p.add_argument(
            "--seeds", type=arg_type(positive_int), metavar="K", help="seeds 0 … K-1 (default: the preset's)"
        )
        p.add_argument("--steps", type=arg_type(positive_int), metavar="T", help="horizon (default: 120)")
        p.add_argument(
            "--variants",
            nargs="+",
            choices=[v.label for v in VARIANTS],
            metavar="V",
            help="variant labels (default: all)",
        )
        arena_flags(p)
        p.add_argument("--out", type=Path, default=Path("results/ablation"), help="output folder")
        p.add_argument("--workers", type=arg_type(positive_int), default=1, help="worker processes (default: 1)")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        p.add_argument("--no-figures", action="store_true", help="no PNG figure")

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        try:
            cfg = config_from_args(args)
        except ValueError as err:
            return usage_error(err)
        start = time.perf_counter()
        out = args.out
        with folder_lock(out):
            result = run_sweep(
                ablation_plan(cfg),
                ResultStore(out / "results.jsonl"),
                workers=args.workers,
                progress=not args.no_progress,
                desc="ablation",
            )
            if not result.records:
                print("no episodes to tabulate: no table was written", file=sys.stderr)
                return 3
            text = write_study_tables(out, *ablation_table(result.records))
            written = ["table.md", "table.csv"]
            if not args.no_figures:
                written.append(ablation_figure(result.records, out / "ablation.png").name)
            write_manifest(out, "ablation", argv)
        print(text)
        print(
            f"\n{len(result.records)} episodes ({result.reused} from an earlier run, {len(result.failures)} failed) in "
            f"{time.perf_counter() - start:.1f} s; wrote {', '.join(written)} in {out}"
        )
        return 1 if result.failures else 0
