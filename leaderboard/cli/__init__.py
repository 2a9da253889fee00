"""``spin-leaderboard``: reproduce the paper's tables and figures, and score your own policy.

Each subcommand is a :class:`~leaderboard.cli.base.SubCommand` (its flags and what it runs),
registered in :data:`COMMANDS`, in a module of its own (the paper's four sweeps, which share one
study, together in :mod:`leaderboard.cli.paper`); ``run`` is the default. The paper's studies:
``run`` (Table 1), ``stress`` (Table 2), ``robustness`` (Figs 5–6), ``scaling`` (Fig 4,
and ``--preset swarm``), ``tensor-bench`` (Fig 3) and ``diagnostics`` (Fig 2); beyond it:
``site`` (the web leaderboard), ``latency`` (controller cost), ``verify`` (a submission on
fresh seeds), ``ablation`` (SPIN's stages), ``budget`` (a trainer's curve) and ``faults``
(every method under five faults). Each writes
into ``--out`` (default ``results/<subcommand>``; see :mod:`leaderboard.studies.paper`).

Exit status (:data:`EXIT_CODES`): 0 everything ran and was written; 1 some cells failed
(the others complete and are written); 2 bad arguments; 3 nothing was written (every cell
failed, nothing was left to run, or ``--out`` cannot be written); 4 ``--out`` is in use by
another run; 130 interrupted (a rerun resumes). ``--policy`` imports and runs the named
module's code; only then is the current directory put on ``sys.path``.

May import: :mod:`leaderboard.studies` and everything below it (docs/architecture.md).
"""

from __future__ import annotations

import os

# Small matrices run fastest single-threaded, and parallel workers must not oversubscribe:
# the command's choice, made before numpy loads (the library never sets it).
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

from leaderboard.argtypes import unrecognized  # noqa: E402
from leaderboard.cli.ablation import Ablation  # noqa: E402
from leaderboard.cli.base import (  # noqa: E402
    EXIT_CODES,
    EXIT_FAILED_CELLS,
    EXIT_IN_USE,
    EXIT_INTERRUPTED,
    EXIT_NOTHING_WRITTEN,
    EXIT_OK,
    EXIT_USAGE,
    SubCommand,
    sweep_config,
)
from leaderboard.cli.budget import Budget  # noqa: E402
from leaderboard.cli.faults import Faults  # noqa: E402
from leaderboard.cli.latency import Latency  # noqa: E402
from leaderboard.cli.paper import Diagnostics, Robustness, Run, Stress  # noqa: E402
from leaderboard.cli.scaling import Scaling  # noqa: E402
from leaderboard.cli.site import Site  # noqa: E402
from leaderboard.cli.tensor_bench import TensorBench  # noqa: E402
from leaderboard.cli.verify import Verify  # noqa: E402
from leaderboard.sandbox.confine import not_dumpable  # noqa: E402
from leaderboard.sandbox.factories import is_third_party  # noqa: E402
from spin_envs.config import unknown_name  # noqa: E402

__all__ = [
    "COMMANDS",
    "EXIT_CODES",
    "EXIT_FAILED_CELLS",
    "EXIT_INTERRUPTED",
    "EXIT_IN_USE",
    "EXIT_NOTHING_WRITTEN",
    "EXIT_OK",
    "EXIT_USAGE",
    "SUBCOMMANDS",
    "build_parser",
    "main",
    "sweep_config",
]

#: The one table of subcommands, in the order of ``spin-leaderboard --help``.
COMMANDS: dict[str, SubCommand] = {
    c.name: c
    for c in (
        Run(),
        Stress(),
        Robustness(),
        Scaling(),
        TensorBench(),
        Diagnostics(),
        Site(),
        Latency(),
        Verify(),
        Ablation(),
        Budget(),
        Faults(),
    )
}
#: Each subcommand's one-line help.
SUBCOMMANDS: dict[str, str] = {name: c.help for name, c in COMMANDS.items()}


def build_parser() -> argparse.ArgumentParser:
    """The ``spin-leaderboard`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="spin-leaderboard",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Score swarm policies on the spin-bench scenarios and reproduce the SPIN paper's tables and figures.",
        epilog="Without a subcommand, 'run' is meant: 'spin-leaderboard --seeds 2' is 'spin-leaderboard run --seeds 2'.\n"
        "Every subcommand takes reduced sizes for a quick look (e.g. --seeds 2 --n 25); see\n"
        "'spin-leaderboard SUBCOMMAND --help' for its own defaults. Outputs: DIR/results.jsonl\n"
        "(resumable), table.md, table.csv, summary.csv and PNG figures.",
    )
    sub = parser.add_subparsers(dest="study", metavar="SUBCOMMAND")
    parsers = {name: command.create(sub) for name, command in COMMANDS.items()}
    parser.epilog = (
        (parser.epilog or "")
        + "\n\n"
        + _flag_help(parsers["run"], "flags of 'run' (stress, robustness, scaling and diagnostics take the same)")
        + "\n\n"
        + _flag_help(
            parsers["tensor-bench"],
            "flags of 'tensor-bench' (and --out, --no-progress, --no-figures)",
            "what to run",
        )
    )
    return parser


def _flag_help(parser: argparse.ArgumentParser, heading: str, group_title: str | None = None) -> str:
    """The option list of ``parser`` (without its usage line; one group only if named), for the top-level help."""
    formatter = parser._get_formatter()
    formatter.start_section(heading)
    for group in parser._action_groups:
        if group_title is not None and group.title != group_title:
            continue
        formatter.add_arguments([a for a in group._group_actions if a.option_strings and a.dest != "help"])
    formatter.end_section()
    return formatter.format_help().rstrip()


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
    project = os.path.realpath(Path(__file__).resolve().parents[2])
    if cwd != project:
        sys.path[:] = [p for p in sys.path if os.path.realpath(p or ".") != cwd]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``spin-leaderboard`` and ``python -m leaderboard``; returns an :data:`EXIT_CODES` status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if argv and not argv[0].startswith("-") and argv[0] not in COMMANDS:  # no subcommand takes a positional
        parser.error(unknown_name("subcommand", argv[0], list(COMMANDS)))
    if not argv or (argv[0] not in COMMANDS and argv[0] not in ("-h", "--help")):
        argv = ["run", *argv]
    args, extras = parser.parse_known_args(argv)
    if extras:
        command_parser = COMMANDS[args.study].create(argparse.ArgumentParser(prog=parser.prog).add_subparsers())
        command_parser.error(unrecognized(command_parser, extras))
    _policy_path(args)
    not_dumpable()  # the evaluator's records and envs: out of reach of every other process of its user
    return COMMANDS[args.study].execute(args, argv)


if __name__ == "__main__":
    sys.exit(main())
