"""``spin-leaderboard latency``: per-step controller cost (:mod:`leaderboard.studies.latency`).

Exit status: 0; 1 if some cells failed; 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from leaderboard.argtypes import arg_type
from leaderboard.cli.base import SubCommand, at_least, grid_flags, usage_error
from leaderboard.evaluation.arena import arena_flags
from leaderboard.sandbox.factories import validate_policy_name
from leaderboard.storage.manifest import write_manifest
from leaderboard.studies.latency import DEFAULT_SCENARIOS, LatencyConfig, markdown, run_latency
from leaderboard.studies.sweeps import DEFAULT_POLICIES

__all__ = ["Latency"]


class Latency(SubCommand):
    """Controller latency, memory and state size per method, scenario and N."""

    name = "latency"
    help = "per-step controller latency (p50/p99 after warm-up, wall and CPU), peak traced memory, state size"

    def add_args(self, parser: argparse.ArgumentParser) -> None:
        p = parser
        grid_flags(p, DEFAULT_SCENARIOS, "(up to 1,000 for the controllers that run there)")
        p.add_argument(
            "--policies",
            nargs="+",
            type=arg_type(validate_policy_name),
            metavar="P",
            help=f"built-in names or module:factory (default: {' '.join(DEFAULT_POLICIES)}, leaving out with a "
            "note any that cannot be built for a cell, e.g. mappo without a checkpoint)",
        )
        p.add_argument(
            "--trials", type=at_least(1), default=5, metavar="K", help="timed episodes per cell (default: 5)"
        )
        p.add_argument(
            "--warmup",
            type=at_least(0),
            default=10,
            metavar="W",
            help="leading steps per episode not timed (default: 10)",
        )
        p.add_argument("--first-seed", type=int, default=0, metavar="S", help="seed of the first trial (default: 0)")
        arena_flags(p)
        p.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: results/latency)")
        p.add_argument("--no-figures", action="store_true", help="write the tables only")

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        try:
            return self._execute(args, argv)
        except ValueError as err:
            return usage_error(err)

    def _execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        cfg = LatencyConfig(
            scenarios=tuple(args.scenarios),
            policies=tuple(args.policies or DEFAULT_POLICIES),
            policies_explicit=bool(args.policies),
            n_agents=tuple(args.n),
            trials=args.trials,
            steps=args.steps,
            warmup=args.warmup,
            first_seed=args.first_seed,
            arena_size=args.arena_size,
            density=args.density or "fixed",
        )
        out = args.out or Path("results") / "latency"
        start = time.perf_counter()
        report = (lambda text: None) if args.no_progress else (lambda text: print(text, file=sys.stderr))
        rows, failures = run_latency(cfg, out, figures=not args.no_figures, report=report)
        write_manifest(out, "latency", argv)
        print(markdown(rows) if rows else "no cell was measured", end="")
        for message in failures:
            print(f"error: {message}", file=sys.stderr)
        figure = "" if args.no_figures or not rows else ", latency.png"
        print(
            f"\n{len(rows)} cells ({len(failures)} failed) in {time.perf_counter() - start:.1f} s; "
            f"wrote {out}/latency.csv, latency.md, results.jsonl{figure}"
        )
        return 1 if failures else 0
