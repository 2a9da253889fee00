"""What every ``spin-leaderboard`` subcommand shares: the :class:`SubCommand` base and the flags of the sweeps.

A subcommand is one module of :mod:`leaderboard.cli` with one :class:`SubCommand`: its name
and help, :meth:`~SubCommand.add_args` (its flags) and :meth:`~SubCommand.execute` (run its
study from the parsed flags, return an exit status of :data:`EXIT_CODES`). The sweeps of the
paper (``run``, ``stress``, ``robustness``, ``scaling``, ``diagnostics``) share their flags
through :class:`SweepCommand`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar

from leaderboard.argtypes import arg_type, memory_size, nonneg_float, positive_float, positive_int
from leaderboard.evaluation.arena import arena_flags
from leaderboard.evaluation.starts import load_starts
from leaderboard.execution.parallel import DEFAULT_EPISODE_TIMEOUT
from leaderboard.sandbox.confine import DEFAULT_POLICY_CPU_S, DEFAULT_POLICY_MEMORY, PolicyLimits
from leaderboard.sandbox.factories import validate_policy_name
from leaderboard.studies.base import (
    EXIT_CODES,
    EXIT_FAILED_CELLS,
    EXIT_IN_USE,
    EXIT_INTERRUPTED,
    EXIT_NOTHING_WRITTEN,
    EXIT_OK,
    EXIT_USAGE,
    RunOptions,
)
from leaderboard.studies.paper import run_sweep_study
from leaderboard.studies.presets import FULL_SEEDS, PRESET_STUDIES, PRESETS, preset_config
from leaderboard.studies.sweeps import COUPLINGS, DEFAULT_POLICIES, DEFAULTS, SweepConfig, validate_scenario

__all__ = [
    "EXIT_CODES",
    "EXIT_FAILED_CELLS",
    "EXIT_INTERRUPTED",
    "EXIT_IN_USE",
    "EXIT_NOTHING_WRITTEN",
    "EXIT_OK",
    "EXIT_USAGE",
    "SubCommand",
    "SweepCommand",
    "add_policy_flags",
    "add_run_flags",
    "add_sweep_flags",
    "at_least",
    "fraction",
    "grid_flags",
    "run_options",
    "sweep_config",
    "usage_error",
]


class SubCommand:
    """One subcommand: its name and help, its flags, and what it runs."""

    #: The subcommand's name on the command line.
    name: ClassVar[str]
    #: One line for ``spin-leaderboard --help`` and the subcommand's description.
    help: ClassVar[str]

    def create(self, subparsers: Any) -> argparse.ArgumentParser:
        """Add the subcommand and its flags to ``subparsers``; its parser."""
        # argparse %-formats a help string: a literal % ("95% intervals") must be doubled.
        parser: argparse.ArgumentParser = subparsers.add_parser(
            self.name, help=self.help.replace("%", "%%"), description=self.help
        )
        self.add_args(parser)
        return parser

    def add_args(self, parser: argparse.ArgumentParser) -> None:
        """Add the subcommand's flags."""
        raise NotImplementedError

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        """Run what ``args`` ask for (``argv``: the command line, for the folder's ``study.json``); an exit status."""
        raise NotImplementedError


def usage_error(err: Exception) -> int:
    """Print a bad argument's message as a usage error; :data:`EXIT_USAGE`."""
    print(f"spin-leaderboard: error: {err}", file=sys.stderr)
    return EXIT_USAGE


def at_least(minimum: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer >= ``minimum``."""

    def check(text: str) -> int:
        value = int(text)
        if value < minimum:
            raise ValueError(f"expected an integer >= {minimum}, got {text!r}")
        return value

    check.__name__ = f"integer >= {minimum}"
    return arg_type(check)


def fraction(text: str) -> float:
    """A number in (0, 1)."""
    value = float(text)
    if not 0 < value < 1:
        raise ValueError(f"expected a number in (0, 1), got {text!r}")
    return value


def grid_flags(p: argparse.ArgumentParser, scenarios: Sequence[str], what: str) -> None:
    """``--scenarios``, ``--n``, ``--steps`` and ``--no-progress`` of a study that is not a sweep (latency, verify)."""
    p.add_argument(
        "--scenarios",
        nargs="+",
        type=arg_type(validate_scenario),
        default=list(scenarios),
        metavar="S",
        help=f"registered scenario names or ids (default: {' '.join(scenarios)})",
    )
    p.add_argument(
        "--n", nargs="+", type=at_least(1), default=[10], metavar="N", help=f"swarm sizes {what} (default: 10)"
    )
    p.add_argument("--steps", type=at_least(1), default=120, metavar="T", help="steps per episode (default: 120)")
    p.add_argument("--no-progress", action="store_true", help="print less while running")


def add_policy_flags(g: Any, scenarios_default: str) -> None:
    """``--scenarios``, ``--policies`` and ``--policy``: what every sweep of policies over scenarios takes.

    Args:
        g: The argument group (or parser) to add them to.
        scenarios_default: What ``--scenarios`` defaults to, for its help.
    """
    g.add_argument(
        "--scenarios",
        nargs="+",
        type=arg_type(validate_scenario),
        metavar="S",
        help=f"registered scenario names or ids (default: {scenarios_default})",
    )
    g.add_argument(
        "--policies",
        nargs="+",
        type=arg_type(validate_policy_name),
        metavar="P",
        help="policies: built-in names (spin apf cbba cbba_local lloyd random mappo) or module:factory; "
        f"named policies always run (default: {' '.join(DEFAULT_POLICIES)}, leaving out any that "
        "cannot be built here, e.g. mappo without a checkpoint, with a note)",
    )
    g.add_argument(
        "--policy",
        action="append",
        default=[],
        type=arg_type(validate_policy_name),
        metavar="MODULE:FACTORY",
        help="add a third-party policy: an importable factory(env) -> policy obeying the spin_policies "
        "protocol. This imports and runs that module's code (in processes of its own; the factory gets an "
        "observation-only view of the env); the current directory is put on sys.path for it. Repeatable",
    )


def add_sweep_flags(
    p: argparse.ArgumentParser,
    study: str,
    *,
    preset: bool = True,
    dropout_note: str = "",
    density_default: str = "fixed",
) -> None:
    """Add the grid flags of a sweep study (``run``, ``stress``, ...) with ``DEFAULTS[study]`` in their help.

    Args:
        preset: Add ``--preset default|full`` (where the study has a full preset).
        dropout_note: Appended to ``--dropout``'s help.
        density_default: ``--density``'s default, in its help.
    """
    d = DEFAULTS[study]
    g = p.add_argument_group("what to run (defaults are the paper's)")
    if preset and study in PRESET_STUDIES:
        g.add_argument(
            "--preset",
            choices=PRESETS,
            default="default",
            help=f"default: the paper's grid; full: the same grid with {FULL_SEEDS[study]} seeds, enough for "
            "intervals that separate the methods (docs/leaderboard.md; flags below apply on top) (default: default)",
        )
    add_policy_flags(g, " ".join(d.scenarios))
    g.add_argument(
        "--seeds", type=arg_type(positive_int), metavar="K", help=f"number of seeds (default: {len(d.seeds)})"
    )
    g.add_argument("--first-seed", type=int, default=0, metavar="S", help="seeds are S, S+1, ..., S+K-1 (default: 0)")
    g.add_argument(
        "--n",
        nargs="+",
        type=arg_type(positive_int),
        metavar="N",
        help=f"swarm sizes (default: {' '.join(map(str, d.n_agents))})",
    )
    g.add_argument("--steps", type=arg_type(positive_int), metavar="T", help=f"horizon (default: {d.steps})")
    g.add_argument(
        "--noise",
        nargs="+",
        type=arg_type(nonneg_float),
        metavar="SIGMA",
        help=f"Gaussian observation-noise levels (default: {' '.join(map(str, d.noise))})",
    )
    g.add_argument(
        "--dropout",
        nargs="+",
        type=arg_type(nonneg_float),
        metavar="R",
        help=f"coordinate-dropout rates (default: {' '.join(map(str, d.dropout))})" + dropout_note,
    )
    g.add_argument(
        "--coupling",
        nargs="+",
        choices=COUPLINGS,
        metavar="MODE",
        help="SPIN coupling modes, one SPIN row each: product (the paper's) and/or interference (default: product)",
    )
    g.add_argument(
        "--mapper",
        choices=("paper", "trained"),
        default="paper",
        help="SPIN's frozen mapper: paper (the prototype's weights) or trained (default: paper)",
    )
    g.add_argument(
        "--mappo-checkpoints",
        metavar="DIR",
        help="MAPPO checkpoints DIR/<scenario>.pt (from spin-mappo-train --export) instead of the shipped ones",
    )
    g.add_argument(
        "--starts",
        type=arg_type(load_starts),
        metavar="SET",
        help="replay recorded starts instead of seeded ones: 'paper' (the 15 starts of the paper's Table 1) or "
        "an .npz file in the same layout (docs/leaderboard.md); seeds are then trial indices (default: all of them), "
        "the scenarios and the horizon those of the set; writes starts_comparison.md/.csv beside the recorder's finals",
    )
    arena_flags(g, density_default)


def add_run_flags(p: argparse.ArgumentParser, study: str, *, episodes: bool = True, timed: bool = False) -> None:
    """Add the flags of how a study runs: workers and backend (``episodes``), ``--out`` and the switches.

    Args:
        episodes: Whether the study runs episodes (else it has only ``--out``, ``--no-progress``, ``--no-figures``).
        timed: Whether its results are timings (then one worker by default).
    """
    g = p.add_argument_group("how to run")
    default_workers = 1 if timed else max(1, min(os.cpu_count() or 1, 8))
    if episodes:
        g.add_argument(
            "--workers",
            type=arg_type(positive_int),
            default=default_workers,
            metavar="W",
            help=f"local worker processes; results are identical for any W (default: {default_workers}"
            + (": timings are measured" if timed else "")
            + ")",
        )
        g.add_argument(
            "--backend",
            choices=("process", "ray"),
            default="process",
            help="process: local processes; ray: Ray tasks (pip install 'spin-bench[ray]') (default: process)",
        )
        g.add_argument(
            "--address",
            metavar="ADDR",
            help="Ray cluster to join (e.g. 'auto' or 'ray://host:10001'); default: start a local one",
        )
        g.add_argument(
            "--episode-timeout",
            type=arg_type(positive_float),
            default=DEFAULT_EPISODE_TIMEOUT,
            metavar="SECONDS",
            help="stop an episode (or the import of a --policy module) that takes longer and fail that cell "
            f"(default: {DEFAULT_EPISODE_TIMEOUT:g})",
        )
        g.add_argument(
            "--policy-memory",
            type=arg_type(memory_size),
            default=DEFAULT_POLICY_MEMORY,
            metavar="SIZE",
            help="address space each --policy module's process may add to what it starts with; a policy that "
            "needs more fails its cells, naming this limit (default: 4GiB)",
        )
        g.add_argument(
            "--policy-cpu",
            type=arg_type(positive_float),
            default=DEFAULT_POLICY_CPU_S,
            metavar="SECONDS",
            help="CPU seconds each --policy module's process may use; it is replaced once it has used half "
            f"(default: {DEFAULT_POLICY_CPU_S:g})",
        )
    g.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help=f"output folder (default: results/{study}); one run at a time (others exit with status 4)",
    )
    g.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    g.add_argument("--no-figures", action="store_true", help="write the tables only")


def sweep_config(args: argparse.Namespace) -> SweepConfig:
    """The grid of a sweep study from its flags: the preset's, with the flags given on top."""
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


def run_options(args: argparse.Namespace) -> RunOptions:
    """How to run, from the flags of :func:`add_run_flags`."""
    return RunOptions(
        workers=getattr(args, "workers", 1),
        backend=getattr(args, "backend", "process"),
        address=getattr(args, "address", None),
        episode_timeout=getattr(args, "episode_timeout", DEFAULT_EPISODE_TIMEOUT),
        policy_limits=PolicyLimits(
            memory_bytes=getattr(args, "policy_memory", DEFAULT_POLICY_MEMORY),
            cpu_seconds=getattr(args, "policy_cpu", DEFAULT_POLICY_CPU_S),
        ),
        progress=not args.no_progress,
        figures=not args.no_figures,
    )


class SweepCommand(SubCommand):
    """A sweep of the paper's (:mod:`leaderboard.studies.paper`): the grid flags, then how to run it."""

    #: Whether it takes ``--preset default|full`` (where the study has a full preset).
    preset: ClassVar[bool] = True
    #: Appended to ``--dropout``'s help.
    dropout_note: ClassVar[str] = ""
    #: ``--density``'s default, as its help says it.
    density_default: ClassVar[str] = "fixed"
    #: Whether its results are timings (then one worker by default).
    timed: ClassVar[bool] = False

    def add_args(self, parser: argparse.ArgumentParser) -> None:
        add_sweep_flags(
            parser,
            self.name,
            preset=self.preset,
            dropout_note=self.dropout_note,
            density_default=self.density_default,
        )
        self.add_study_args(parser)
        add_run_flags(parser, self.name, timed=self.timed)

    def add_study_args(self, parser: argparse.ArgumentParser) -> None:
        """Flags of this study only, between the grid's and how to run it."""

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        out = args.out or Path("results") / self.name
        return run_sweep_study(self.name, sweep_config(args), out, argv, run_options(args))
