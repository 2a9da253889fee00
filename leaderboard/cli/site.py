"""``spin-leaderboard site``: a static web leaderboard from result folders (:mod:`leaderboard.reports.site`)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from leaderboard.cli.base import SubCommand, usage_error
from leaderboard.reports.site import build_site

__all__ = ["Site"]


class Site(SubCommand):
    """Build ``SITE/index.html`` from the folders of earlier runs."""

    name = "site"
    help = "a static web leaderboard (SITE/index.html, opens from file://) built from result folders"

    def add_args(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--from",
            dest="folders",
            nargs="+",
            required=True,
            type=Path,
            metavar="DIR",
            help="result folders written by spin-leaderboard (run, stress, ..., latency, verify)",
        )
        parser.add_argument(
            "--out", type=Path, default=Path("site"), metavar="SITE", help="site folder (default: site)"
        )

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        try:
            index = build_site(args.folders, args.out)
        except ValueError as err:
            return usage_error(err)
        print(f"wrote {index} ({len(args.folders)} result folders); open it in a browser, no server needed")
        return 0
