"""``spin-leaderboard site``: a static web leaderboard from result folders (:mod:`leaderboard.reports.site`)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from leaderboard.cli.base import SubCommand, usage_error
from leaderboard.reports.site import build_site

__all__ = ["DEFAULT_SITE", "Site"]

#: Where the site goes without ``--out``: beside the other subcommands' ``results/<subcommand>``,
#: not into the current folder (where ``mkdocs build`` writes the documentation's ``site/``).
DEFAULT_SITE = Path("results") / "site"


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
            "--out", type=Path, default=None, metavar="SITE", help=f"site folder (default: {DEFAULT_SITE})"
        )

    def execute(self, args: argparse.Namespace, argv: Sequence[str]) -> int:
        out = DEFAULT_SITE if args.out is None else args.out
        try:
            index = build_site(args.folders, out)
        except ValueError as err:
            return usage_error(err)
        where = f"{index} (the default; --out SITE chooses another folder)" if args.out is None else f"{index}"
        folders = f"{len(args.folders)} result folder{'' if len(args.folders) == 1 else 's'}"
        print(f"wrote {where} from {folders}; open it in a browser, no server needed")
        return 0
