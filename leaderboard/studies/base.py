"""What every study is: the :class:`Study` protocol, how a run is carried out, and how it ends.

A study says what it runs (its plan of cells, built from its arguments) and what it writes
from the records of those cells (its tables and figures). The CLI's subcommand for a study
parses its flags into the study's arguments, hands over a :class:`RunOptions` and returns
the study's exit status (:data:`EXIT_CODES`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

from leaderboard.execution.parallel import DEFAULT_EPISODE_TIMEOUT
from leaderboard.sandbox.confine import PolicyLimits

__all__ = [
    "EXIT_CODES",
    "EXIT_FAILED_CELLS",
    "EXIT_INTERRUPTED",
    "EXIT_IN_USE",
    "EXIT_NOTHING_WRITTEN",
    "EXIT_OK",
    "EXIT_USAGE",
    "Records",
    "RunOptions",
    "Study",
    "Tables",
]

EXIT_OK, EXIT_FAILED_CELLS, EXIT_USAGE, EXIT_NOTHING_WRITTEN, EXIT_IN_USE, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130
#: Exit status of every subcommand, and what each means.
EXIT_CODES = {
    EXIT_OK: "everything ran and was written",
    EXIT_FAILED_CELLS: "some cells failed; the others were written",
    EXIT_USAGE: "bad arguments",
    EXIT_NOTHING_WRITTEN: "nothing was written (every cell failed, none was left to run, or --out cannot be written)",
    EXIT_IN_USE: "--out is in use by another run",
    EXIT_INTERRUPTED: "interrupted; a rerun resumes",
}

Records = Sequence[Mapping[str, Any]]
#: A study's table: the Markdown rows, the CSV rows and the Markdown columns.
Tables = tuple[list[dict[str, Any]], list[dict[str, Any]], list[str]]


@dataclass(frozen=True)
class RunOptions:
    """How a study's cells are run: none of these changes a result.

    Attributes:
        workers: Local worker processes.
        backend: ``"process"`` (local processes) or ``"ray"``.
        address: The Ray cluster to join (``None``: start a local one).
        episode_timeout: Seconds an episode may take before its cell fails.
        policy_limits: Memory, CPU and process limits of each third-party policy's process.
        progress: Show a progress bar.
        figures: Write the PNG figures (else the tables only).
    """

    workers: int = 1
    backend: Literal["process", "ray"] = "process"
    address: str | None = None
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT
    policy_limits: PolicyLimits = field(default_factory=PolicyLimits)
    progress: bool = True
    figures: bool = True


class Study(Protocol):
    """A study: its name, its unit of work, and what it writes from the records of its cells."""

    #: The subcommand (and the ``study`` of its folder's ``study.json``).
    name: str
    #: What one record is (``"episodes"``, ``"cells"``), for the summary line.
    unit: str

    def tables(self, records: Records) -> Tables:
        """The study's table from its records."""
        ...

    def figures(self, records: Records, out: Path) -> list[Path]:
        """Write the study's figures into ``out``; the paths written."""
        ...
