"""The ``spin-leaderboard`` argument parser: every subcommand, its flags and their help.

The studies' own modules add their flags where they keep them (:mod:`leaderboard.cli_tools`
for ``site``, ``latency`` and ``verify``; :mod:`leaderboard.studies.ablation`,
:mod:`leaderboard.studies.budget_report` and :mod:`leaderboard.studies.swarm`); :mod:`leaderboard.cli` runs
what was parsed.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from leaderboard import cli_tools
from leaderboard.argtypes import arg_type, nonneg_float, positive_float, positive_int
from leaderboard.evaluation.arena import arena_flags
from leaderboard.evaluation.starts import load_starts
from leaderboard.execution.parallel import DEFAULT_EPISODE_TIMEOUT
from leaderboard.sandbox.factories import validate_policy_name
from leaderboard.studies import ablation, budget_report, swarm
from leaderboard.studies.presets import FULL_SEEDS, PRESET_STUDIES, PRESETS
from leaderboard.studies.sweeps import COUPLINGS, DEFAULT_POLICIES, DEFAULTS, validate_scenario
from leaderboard.studies.tensor_bench import STATES

SUBCOMMANDS = {
    "run": "Table 1: the three scenarios x the policies x 5 seeds at N = 10, T = 120, next to the paper's numbers",
    "stress": "Table 2: crowded swarms, N = 25, 50, 75, 100, 3 seeds; final metric, P90 and MAD",
    "robustness": "Figs 5-6: Gaussian noise sigma in {0, .5, 1, 2, 4} and dropout r in {0, .1, .25, .4, .6}; Tracking, MultiGoal",
    "scaling": "Fig 4: controller-step and full-loop runtime and final metrics for N = 4 ... 32 (use --workers 1 for timing)",
    "tensor-bench": "Fig 3: one-site densities by MPS contraction vs explicit enumeration, clique sizes 2-6",
    "diagnostics": "Fig 2: six panels per scenario: task metric, clique count, clique size, policy entropy over time, ...",
    **cli_tools.SUBCOMMANDS,
    "ablation": ablation.DESCRIPTION,
    "budget": budget_report.DESCRIPTION,
}
#: Subcommands whose module brings its own flags (``add_arguments``) and handler (``main``).
OWN_MODULES = {"ablation": ablation, "budget": budget_report}


def _add_sweep_flags(p: argparse.ArgumentParser, study: str) -> None:
    d = DEFAULTS[study]
    g = p.add_argument_group("what to run (defaults are the paper's)")
    if study in PRESET_STUDIES and study != "scaling":  # scaling's --preset is swarm.add_arguments'
        g.add_argument(
            "--preset",
            choices=PRESETS,
            default="default",
            help=f"default: the paper's grid; full: the same grid with {FULL_SEEDS[study]} seeds, enough for "
            "intervals that separate the methods (docs/leaderboard.md; flags below apply on top) (default: default)",
        )
    g.add_argument(
        "--scenarios",
        nargs="+",
        type=arg_type(validate_scenario),
        metavar="S",
        help=f"registered scenario names or ids (default: {' '.join(d.scenarios)})",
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
        help=f"coordinate-dropout rates (default: {' '.join(map(str, d.dropout))})"
        + ("; noise and dropout levels are swept one at a time" if study == "robustness" else ""),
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
    arena_flags(g, "paper with --preset swarm, else fixed" if study == "scaling" else "fixed")


def _add_run_flags(p: argparse.ArgumentParser, study: str) -> None:
    g = p.add_argument_group("how to run")
    default_workers = 1 if study in ("scaling", "tensor-bench") else max(1, min(os.cpu_count() or 1, 8))
    if study != "tensor-bench":
        g.add_argument(
            "--workers",
            type=arg_type(positive_int),
            default=default_workers,
            metavar="W",
            help=f"local worker processes; results are identical for any W (default: {default_workers}"
            + (": timings are measured" if study == "scaling" else "")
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
        "--out",
        type=Path,
        metavar="DIR",
        help=f"output folder (default: results/{study}); one run at a time (others exit with status 4)",
    )
    g.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    g.add_argument("--no-figures", action="store_true", help="write the tables only")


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
    for name, text in SUBCOMMANDS.items():
        # argparse %-formats a help string: a literal % ("95% intervals") must be doubled.
        p = sub.add_parser(name, help=text.replace("%", "%%"), description=text)
        if name in cli_tools.SUBCOMMANDS:
            cli_tools.add_arguments(name, p)
            continue
        if name in OWN_MODULES:
            OWN_MODULES[name].add_arguments(p)
            continue
        if name == "tensor-bench":
            g = p.add_argument_group("what to run")
            g.add_argument(
                "--sizes",
                nargs="+",
                type=arg_type(positive_int),
                default=[2, 3, 4, 5, 6],
                metavar="M",
                help="clique sizes, 1 ... 9 (default: 2 3 4 5 6)",
            )
            g.add_argument(
                "--states",
                nargs="+",
                choices=STATES,
                default=list(STATES),
                metavar="STATE",
                help="clique states: product (chi = 2, SPIN's product mode), interference (chi = 2), "
                "pairwise (chi = rank W <= 5) (default: all)",
            )
            g.add_argument(
                "--seeds",
                type=arg_type(positive_int),
                default=3,
                metavar="K",
                help="random states per cell (default: 3)",
            )
            g.add_argument(
                "--repeats",
                type=arg_type(positive_int),
                default=20,
                metavar="R",
                help="timing repeats per state; the best is kept (default: 20)",
            )
        else:
            _add_sweep_flags(p, name)
        if name == "scaling":
            swarm.add_arguments(p)
        _add_run_flags(p, name)
    parser.epilog = (
        (parser.epilog or "")
        + "\n\n"
        + _flag_help(sub.choices["run"], "flags of 'run' (stress, robustness, scaling and diagnostics take the same)")
        + "\n\n"
        + _flag_help(
            sub.choices["tensor-bench"],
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
