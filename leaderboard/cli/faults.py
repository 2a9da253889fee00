"""``spin-leaderboard faults``: every method under attrition, stuck actuators, byzantine positions,
observation delay and link loss, level by level (:mod:`leaderboard.studies.faults`).

Exit status as the studies': 0; 1 some cells failed; 2 bad arguments; 3 nothing written;
4 ``--out`` in use; 130 interrupted (a rerun resumes).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from leaderboard.argtypes import arg_type, nonneg_float, positive_int
from leaderboard.cli.base import SubCommand, add_policy_flags, add_run_flags, run_options, usage_error
from leaderboard.studies.faults import FAULT_LEVELS, PRESETS, STUDY, FaultsConfig, fault_plan
from leaderboard.studies.paper import run_plan_study
from leaderboard.studies.sweeps import COUPLINGS, DEFAULT_POLICIES

__all__ = ["Faults", "config_from_args"]


def config_from_args(args: argparse.Namespace) -> FaultsConfig:
    """The preset, with the flags given on top of it.

    Raises:
        ValueError: naming the flag whose value is refused.
    """
    cfg = PRESETS[args.preset]
    changes: dict[str, Any] = {}
    if args.scenarios:
        changes["scenarios"] = tuple(args.scenarios)
    if args.policies or args.policy:
        changes["policies"] = tuple(dict.fromkeys(tuple(args.policies or DEFAULT_POLICIES) + tuple(args.policy)))
        changes["policies_explicit"] = bool(args.policies)
    if args.seeds is not None:
        changes["seeds"] = tuple(range(args.first_seed, args.first_seed + args.seeds))
    elif args.first_seed:
        changes["seeds"] = tuple(s + args.first_seed for s in cfg.seeds)
    if args.n is not None:
        changes["n_agents"] = args.n
    if args.steps is not None:
        changes["steps"] = args.steps
    levels = dict(cfg.levels)
    if args.faults:
        levels = {f: levels.get(f, FAULT_LEVELS[f]) for f in args.faults}
    for fault in FAULT_LEVELS:
        given = getattr(args, fault)
        if given is not None:
            if fault not in levels:
                raise ValueError(f"--{fault.replace('_', '-')} is invalid without {fault} in --faults")
            chosen = [int(v) if fault == "obs_delay" and float(v).is_integer() else v for v in given]
            levels[fault] = tuple(dict.fromkeys([0, *chosen]))
    changes["levels"] = tuple(levels.items())
    if args.coupling:
        changes["couplings"] = tuple(args.coupling)
    changes["mapper"], changes["mappo_checkpoints"] = args.mapper, args.mappo_checkpoints
    changes["extra_mappo"] = args.extra_mappo
    return replace(cfg, **changes)


class Faults(SubCommand):
    """The faults study's grid; its records, table and degradation figure."""

    name = "faults"
    help = (
        "every method under attrition, stuck actuators, byzantine positions, observation delay and link loss, "
        "4 levels each incl. 0, 3 scenarios: IQM of the final metric with 95% intervals, fraction lost, safety"
    )

    def add_args(self, parser: argparse.ArgumentParser) -> None:
        g = parser.add_argument_group("what to run")
        quick, full = PRESETS["quick"], PRESETS["full"]
        g.add_argument(
            "--preset",
            choices=sorted(PRESETS),
            default="quick",
            help=f"quick: {len(quick.seeds)} seeds of {quick.steps} steps, a few minutes on 2 cores; full: "
            f"{len(full.seeds)} seeds of {full.steps} steps (flags below apply on top) (default: quick)",
        )
        add_policy_flags(g, "all")
        g.add_argument(
            "--seeds", type=arg_type(positive_int), metavar="K", help="number of seeds (default: the preset's)"
        )
        g.add_argument("--first-seed", type=int, default=0, metavar="S", help="seeds are S, S+1, … (default: 0)")
        g.add_argument("--n", type=arg_type(positive_int), metavar="N", help="swarm size (default: 10)")
        g.add_argument("--steps", type=arg_type(positive_int), metavar="T", help="horizon (default: the preset's)")
        g.add_argument(
            "--faults", nargs="+", choices=list(FAULT_LEVELS), metavar="F", help="faults to sweep (default: all five)"
        )
        for fault, levels in FAULT_LEVELS.items():
            g.add_argument(
                f"--{fault.replace('_', '-')}",
                nargs="+",
                type=arg_type(nonneg_float),
                metavar="L",
                help=f"levels of {fault}; 0 is always included (default: {' '.join(f'{v:g}' for v in levels)})",
            )
        g.add_argument("--coupling", nargs="+", choices=COUPLINGS, metavar="MODE", help="SPIN coupling modes")
        g.add_argument("--mapper", choices=("paper", "trained"), default="paper", help="SPIN's mapper (default: paper)")
        g.add_argument("--mappo-checkpoints", metavar="DIR", help="MAPPO checkpoints DIR/<scenario>.pt")
        g.add_argument(
            "--extra-mappo",
            metavar="DIR",
            help="also score MAPPO checkpoints DIR/<scenario>.pt (e.g. trained with spin-mappo-train --set "
            "attrition_rate=0.3) as a row of their own beside the default MAPPO row",
        )
        add_run_flags(parser, self.name)

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        try:
            cfg = config_from_args(args)
        except ValueError as err:
            return usage_error(err)
        out = args.out or Path("results") / self.name
        return run_plan_study(STUDY, lambda: fault_plan(cfg), out, argv, run_options(args))
