"""``spin-leaderboard budget``: a trainer's final task metric against its training frames.

The study is :mod:`leaderboard.studies.budget`. Writes into ``--out`` (default
``results/budget``) ``results.jsonl`` (one record per episode, resumable like every study),
``table.md``, ``table.csv``, ``budget.png`` and ``study.json``. Exit status as for the
studies: 0; 1 some cells failed; 2 bad arguments; 3 nothing written; 4 ``--out`` in use;
130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from leaderboard.argtypes import arg_type, positive_float, positive_int
from leaderboard.cli.base import EXIT_IN_USE, EXIT_INTERRUPTED, SubCommand, run_options, usage_error
from leaderboard.evaluation.scenarios import ordered_scenarios, resolve
from leaderboard.execution.parallel import DEFAULT_EPISODE_TIMEOUT
from leaderboard.sandbox.factories import validate_policy_name
from leaderboard.storage.files import FolderInUse, folder_lock
from leaderboard.studies.budget import (
    DEFAULT_REFERENCES,
    PRESET_SEEDS,
    BudgetConfig,
    Snapshot,
    parse_snapshot,
    run_budget,
    snapshots_from_folder,
)
from leaderboard.studies.sweeps import ALL_SCENARIOS

__all__ = ["Budget", "config_from_args"]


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


class Budget(SubCommand):
    """Snapshots of a trainer scored like every policy, against the hand-written controllers."""

    name = "budget"
    help = (
        "a trainer's final task metric against its training frames (snapshot checkpoints or module:factory "
        "entries), with SPIN, APF, CBBA and Lloyd as reference lines: IQM and 95% intervals per scenario"
    )

    def add_args(self, parser: argparse.ArgumentParser) -> None:
        p = parser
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
        g.add_argument(
            "--scenarios", nargs="+", metavar="S", help="scenarios to score (default: those of the snapshots)"
        )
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

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        try:
            cfg = config_from_args(args)
        except ValueError as err:
            return usage_error(err)
        out = args.out
        try:
            with folder_lock(out):
                return run_budget(cfg, out, argv, run_options(args))
        except FolderInUse as err:
            print(f"spin-leaderboard: error: --out {err}", file=sys.stderr)
            return EXIT_IN_USE
        except KeyboardInterrupt:
            print(f"\nspin-leaderboard: interrupted; a rerun of the same command resumes from {out}", file=sys.stderr)
            return EXIT_INTERRUPTED
