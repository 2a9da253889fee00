"""``spin-leaderboard verify``: re-score a submission on fresh seeds (:mod:`leaderboard.studies.verify`).

Exit status: 0; 1 if some cells failed; 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from leaderboard.argtypes import arg_type, nonneg_float
from leaderboard.cli.base import SubCommand, at_least, fraction, grid_flags, usage_error
from leaderboard.evaluation.arena import arena_flags
from leaderboard.sandbox.factories import validate_policy_name
from leaderboard.storage.manifest import write_manifest
from leaderboard.studies.sweeps import DEFAULTS
from leaderboard.studies.verify import VerifyConfig, run_verify, summary

__all__ = ["Verify"]


class Verify(SubCommand):
    """Flag the cells where a policy's public-seed result lies outside its fresh-seed interval."""

    name = "verify"
    help = (
        "re-score a policy on fresh seeds from the OS's randomness and flag cells where its public-seed "
        "result lies outside the fresh interval"
    )

    def add_args(self, parser: argparse.ArgumentParser) -> None:
        p = parser
        grid_flags(p, DEFAULTS["run"].scenarios, "")
        p.add_argument(
            "--policy",
            required=True,
            type=arg_type(validate_policy_name),
            metavar="POLICY",
            help="the policy to verify: a built-in name or module:factory (the current directory is on sys.path)",
        )
        p.add_argument(
            "--public",
            type=Path,
            metavar="DIR",
            help="a results folder holding the policy's public-seed episodes (default: score them here)",
        )
        p.add_argument(
            "--public-seeds", type=at_least(1), default=5, metavar="K", help="public seeds 0 ... K-1 (default: 5)"
        )
        p.add_argument(
            "--seeds", type=at_least(2), default=30, metavar="K", help="fresh seeds drawn from the OS (default: 30)"
        )
        p.add_argument(
            "--confidence",
            type=arg_type(fraction),
            default=0.95,
            metavar="C",
            help="coverage of the intervals (default: 0.95)",
        )
        p.add_argument(
            "--workers", type=at_least(1), default=1, metavar="W", help="local worker processes (default: 1)"
        )
        p.add_argument(
            "--noise",
            nargs="+",
            type=arg_type(nonneg_float),
            default=[0.0],
            metavar="SIGMA",
            help="Gaussian observation-noise levels, each a cell (default: 0.0)",
        )
        p.add_argument(
            "--dropout",
            nargs="+",
            type=arg_type(nonneg_float),
            default=[0.0],
            metavar="R",
            help="coordinate-dropout rates, each a cell (default: 0.0)",
        )
        arena_flags(p)
        p.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: results/verify)")

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        try:
            return self._execute(args, argv)
        except ValueError as err:
            return usage_error(err)

    def _execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        cfg = VerifyConfig(
            policy=args.policy,
            scenarios=tuple(args.scenarios),
            n_agents=tuple(args.n),
            steps=args.steps,
            public_seeds=tuple(range(args.public_seeds)),
            fresh=args.seeds,
            confidence=args.confidence,
            density=args.density or "fixed",
            arena_size=args.arena_size,
            noise=tuple(args.noise),
            dropout=tuple(args.dropout),
        )
        out = args.out or Path("results") / "verify"
        report = (lambda text: None) if args.no_progress else (lambda text: print(text, file=sys.stderr))
        verdict = run_verify(
            cfg, out, public_dir=args.public, workers=args.workers, progress=not args.no_progress, report=report
        )
        write_manifest(out, "verify", argv, policy=args.policy)
        print(summary(verdict))
        for message in verdict.failures:
            print(f"error: {message}", file=sys.stderr)
        print(f"wrote {out}/verify.csv, verify.md, fresh_seeds.json, fresh_results.jsonl")
        return 1 if verdict.failures else 0
