"""The ``site``, ``latency`` and ``verify`` subcommands of ``spin-leaderboard``: flags and handlers.

:mod:`leaderboard.cli` adds these to its parser and hands them their parsed arguments. Exit
status as for the studies: 0; 1 if some cells failed; 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from leaderboard.argtypes import arg_type
from leaderboard.evaluation.arena import arena_flags
from leaderboard.reports.site import build_site
from leaderboard.sandbox.factories import validate_policy_name
from leaderboard.storage.manifest import write_manifest
from leaderboard.studies.latency import DEFAULT_SCENARIOS, LatencyConfig, markdown, run_latency
from leaderboard.studies.sweeps import DEFAULT_POLICIES, DEFAULTS, validate_scenario
from leaderboard.studies.verify import VerifyConfig, run_verify, summary

__all__ = ["SUBCOMMANDS", "add_arguments", "main"]

SUBCOMMANDS = {
    "site": "a static web leaderboard (SITE/index.html, opens from file://) built from result folders",
    "latency": "per-step controller latency (p50/p99 after warm-up, wall and CPU), peak traced memory, state size",
    "verify": "re-score a policy on fresh seeds from the OS's randomness and flag cells where its public-seed "
    "result lies outside the fresh interval",
}


def _at_least(minimum: int) -> Callable[[str], int]:
    def check(text: str) -> int:
        value = int(text)
        if value < minimum:
            raise ValueError(f"expected an integer >= {minimum}, got {text!r}")
        return value

    check.__name__ = f"integer >= {minimum}"
    return arg_type(check)


def _fraction(text: str) -> float:
    value = float(text)
    if not 0 < value < 1:
        raise ValueError(f"expected a number in (0, 1), got {text!r}")
    return value


def _grid_flags(p: argparse.ArgumentParser, scenarios: Sequence[str], what: str) -> None:
    p.add_argument(
        "--scenarios",
        nargs="+",
        type=arg_type(validate_scenario),
        default=list(scenarios),
        metavar="S",
        help=f"registered scenario names or ids (default: {' '.join(scenarios)})",
    )
    p.add_argument(
        "--n", nargs="+", type=_at_least(1), default=[10], metavar="N", help=f"swarm sizes {what} (default: 10)"
    )
    p.add_argument("--steps", type=_at_least(1), default=120, metavar="T", help="steps per episode (default: 120)")
    p.add_argument("--no-progress", action="store_true", help="print less while running")


def add_arguments(name: str, p: argparse.ArgumentParser) -> None:
    """Add the flags of subcommand ``name`` to its parser."""
    if name == "site":
        p.add_argument(
            "--from",
            dest="folders",
            nargs="+",
            required=True,
            type=Path,
            metavar="DIR",
            help="result folders written by spin-leaderboard (run, stress, ..., latency, verify)",
        )
        p.add_argument("--out", type=Path, default=Path("site"), metavar="SITE", help="site folder (default: site)")
        return
    if name == "latency":
        _grid_flags(p, DEFAULT_SCENARIOS, "(up to 1,000 for the controllers that run there)")
        p.add_argument(
            "--policies",
            nargs="+",
            type=arg_type(validate_policy_name),
            metavar="P",
            help=f"built-in names or module:factory (default: {' '.join(DEFAULT_POLICIES)}, leaving out with a "
            "note any that cannot be built for a cell, e.g. mappo without a checkpoint)",
        )
        p.add_argument(
            "--trials", type=_at_least(1), default=5, metavar="K", help="timed episodes per cell (default: 5)"
        )
        p.add_argument(
            "--warmup",
            type=_at_least(0),
            default=10,
            metavar="W",
            help="leading steps per episode not timed (default: 10)",
        )
        p.add_argument("--first-seed", type=int, default=0, metavar="S", help="seed of the first trial (default: 0)")
        arena_flags(p)
        p.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: results/latency)")
        p.add_argument("--no-figures", action="store_true", help="write the tables only")
        return
    _grid_flags(p, DEFAULTS["run"].scenarios, "")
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
        "--public-seeds", type=_at_least(1), default=5, metavar="K", help="public seeds 0 ... K-1 (default: 5)"
    )
    p.add_argument(
        "--seeds", type=_at_least(2), default=30, metavar="K", help="fresh seeds drawn from the OS (default: 30)"
    )
    p.add_argument(
        "--confidence",
        type=arg_type(_fraction),
        default=0.95,
        metavar="C",
        help="coverage of the intervals (default: 0.95)",
    )
    p.add_argument("--workers", type=_at_least(1), default=1, metavar="W", help="local worker processes (default: 1)")
    arena_flags(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: results/verify)")


def _site(args: argparse.Namespace, argv: Sequence[str]) -> int:
    index = build_site(args.folders, args.out)
    print(f"wrote {index} ({len(args.folders)} result folders); open it in a browser, no server needed")
    return 0


def _latency(args: argparse.Namespace, argv: Sequence[str]) -> int:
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


def _verify(args: argparse.Namespace, argv: Sequence[str]) -> int:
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


def main(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """Run subcommand ``args.study`` (``argv``: the command line, for the folder's ``study.json``)."""
    handler = {"site": _site, "latency": _latency, "verify": _verify}[args.study]
    try:
        return handler(args, argv)
    except ValueError as err:
        print(f"spin-leaderboard: error: {err}", file=sys.stderr)
        return 2
