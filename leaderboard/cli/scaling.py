"""``spin-leaderboard scaling``: the paper's Fig 4, and ``--preset swarm`` from N = 10 to N = 10,000.

Without ``--preset swarm`` it is a sweep of :mod:`leaderboard.studies.paper`; with it, the
swarm-scale study of :mod:`leaderboard.studies.swarm` (probes, skipped cells, its own table).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from leaderboard.argtypes import arg_type, positive_float
from leaderboard.cli.base import EXIT_IN_USE, EXIT_INTERRUPTED, SweepCommand, usage_error
from leaderboard.reports import swarm_report
from leaderboard.storage.files import FolderInUse, folder_lock
from leaderboard.storage.manifest import write_manifest
from leaderboard.studies.swarm import (
    DEFAULT_CELL_LIMIT,
    DEFAULT_MEMORY_LIMIT_GIB,
    DEFAULT_STEP_LIMIT,
    PRESET_POLICIES,
    PRESET_SIZES,
    SwarmConfig,
    plan_cells,
    run_swarm,
)
from leaderboard.studies.sweeps import ALL_SCENARIOS

__all__ = ["Scaling", "config_from_args"]


def config_from_args(args: argparse.Namespace) -> SwarmConfig:
    """The preset's config from the ``scaling`` flags.

    Raises:
        ValueError: for a flag the preset does not take (``--starts``, stress levels, ``--mappo-checkpoints``).
    """
    for flag, value in (("--starts", args.starts), ("--noise", args.noise), ("--dropout", args.dropout)):
        if value not in (None, [], [0.0]):
            raise ValueError(f"{flag} is invalid with --preset swarm: the preset runs seeded starts without stress")
    if args.mappo_checkpoints:
        raise ValueError("--mappo-checkpoints is invalid with --preset swarm: name mappo in --policies instead")
    base = SwarmConfig()
    schedule = tuple((n, args.seeds or s, args.steps or t) for n, s, t in base.schedule)
    policies = tuple(dict.fromkeys(tuple(args.policies or PRESET_POLICIES) + tuple(args.policy)))
    return SwarmConfig(
        scenarios=tuple(args.scenarios or ALL_SCENARIOS),
        policies=policies,
        policies_explicit=bool(args.policies),
        sizes=tuple(args.n or PRESET_SIZES),
        schedule=schedule,
        first_seed=args.first_seed,
        density=args.density or "paper",
        arena_size=args.arena_size,
        couplings=tuple(args.coupling or ("product",)),
        mapper=args.mapper,
        step_limit=args.step_limit,
        memory_limit_gib=args.memory_limit,
        cell_limit=args.cell_limit,
    )


class Scaling(SweepCommand):
    """Controller and full-loop runtime against N; ``--preset swarm`` for swarms up to 10,000."""

    name = "scaling"
    help = (
        "Fig 4: controller-step and full-loop runtime and final metrics for N = 4 ... 32 (use --workers 1 for timing)"
    )
    preset = False  # its --preset (default, full or swarm) is the swarm group's
    density_default = "paper with --preset swarm, else fixed"
    timed = True

    def add_study_args(self, parser: argparse.ArgumentParser) -> None:
        """The swarm-scale preset's flags."""
        p = parser
        g = p.add_argument_group("the swarm-scale preset (docs/leaderboard.md)")
        g.add_argument(
            "--preset",
            choices=("default", "full", "swarm"),
            help="default: the paper's grid; full: the same grid with 30 seeds (docs/leaderboard.md); "
            "swarm: N = 10, 100, 1,000, 10,000 at the paper's density (--density paper), every method, seeds and "
            "steps per N (5 x 120, 5 x 120, 3 x 60, 3 x 10; --seeds/--steps set one value for all), into results/swarm",
        )
        g.add_argument(
            "--step-limit",
            type=arg_type(positive_float),
            default=DEFAULT_STEP_LIMIT,
            metavar="SECONDS",
            help=f"with --preset: skip a cell whose controller step takes more CPU time in its probe "
            f"(default: {DEFAULT_STEP_LIMIT:g})",
        )
        g.add_argument(
            "--cell-limit",
            type=arg_type(positive_float),
            default=DEFAULT_CELL_LIMIT,
            metavar="SECONDS",
            help="with --preset: skip a cell whose episodes would take more controller CPU time, seeds x steps x "
            f"its probe's step (default: {DEFAULT_CELL_LIMIT:g})",
        )
        g.add_argument(
            "--memory-limit",
            type=arg_type(positive_float),
            default=DEFAULT_MEMORY_LIMIT_GIB,
            metavar="GIB",
            help=f"with --preset: skip a cell whose probe needs more memory (default: {DEFAULT_MEMORY_LIMIT_GIB:g})",
        )

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        if args.preset == "swarm":
            return self._swarm(args, argv)
        return super().execute(args, argv)

    def _swarm(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        """Run ``scaling --preset swarm``."""
        start = time.perf_counter()
        try:
            cfg = config_from_args(args)
            plan_cells(cfg)  # bad arguments fail before anything is written
        except ValueError as err:
            return usage_error(err)
        out = args.out or Path("results") / "swarm"
        try:
            with folder_lock(out):
                rows, failed = run_swarm(
                    cfg, out, workers=args.workers, backend=args.backend, address=args.address,
                    episode_timeout=args.episode_timeout, progress=not args.no_progress, figures=not args.no_figures,
                )  # fmt: skip
                write_manifest(out, "scaling", argv, preset="swarm", wall_s=round(time.perf_counter() - start, 1))
        except FolderInUse as err:
            print(f"spin-leaderboard: error: --out {err}", file=sys.stderr)
            return EXIT_IN_USE
        except KeyboardInterrupt:
            print(f"\nspin-leaderboard: interrupted; a rerun of the same command resumes from {out}", file=sys.stderr)
            return EXIT_INTERRUPTED
        print(swarm_report.markdown(rows), end="")
        print(
            f"\n{len(rows)} cells ({sum(r['status'] != 'ok' for r in rows)} skipped or failed, {failed} failed episodes) "
            f"in {time.perf_counter() - start:.0f} s; wrote {out}/table.md, table.csv, probes.jsonl, results.jsonl"
            + ("" if args.no_figures else ", swarm_scaling.png")
        )
        return 1 if failed else 0
