"""``python -m leaderboard``: the ``spin-leaderboard`` command."""

import sys

from leaderboard.cli import main

sys.exit(main())
