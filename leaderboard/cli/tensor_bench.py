"""``spin-leaderboard tensor-bench``: the paper's Fig 3, MPS contraction against enumeration.

The study is :func:`leaderboard.studies.paper.run_tensor_study` over
:mod:`leaderboard.studies.tensor_bench`'s cells.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from leaderboard.argtypes import arg_type, positive_int
from leaderboard.cli.base import SubCommand, add_run_flags, run_options
from leaderboard.studies.paper import run_tensor_study
from leaderboard.studies.tensor_bench import STATES

__all__ = ["TensorBench"]


class TensorBench(SubCommand):
    """One-site densities of clique states, timed both ways."""

    name = "tensor-bench"
    help = "Fig 3: one-site densities by MPS contraction vs explicit enumeration, clique sizes 2-6"

    def add_args(self, parser: argparse.ArgumentParser) -> None:
        g = parser.add_argument_group("what to run")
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
        add_run_flags(parser, self.name, episodes=False, timed=True)

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        out = args.out or Path("results") / self.name
        draws = tuple(range(args.seeds))
        return run_tensor_study(args.sizes, args.states, draws, args.repeats, out, argv, run_options(args))
