"""A result folder's manifest, ``study.json``: which study wrote it, the command and when.

Every subcommand writes one (:func:`write_manifest`) beside its records; the site reads it
back (:func:`read_manifest`) to know which study a folder holds and the command that made it.
"""

from __future__ import annotations

import datetime
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from leaderboard.sandbox.confine import PolicyLimits, sandbox_summary
from leaderboard.storage.files import atomic_write_text

__all__ = ["MANIFEST", "read_manifest", "write_manifest"]

MANIFEST = "study.json"


def write_manifest(
    folder: str | Path, study: str, argv: Sequence[str], limits: PolicyLimits | None = None, **extra: Any
) -> Path:
    """Write ``folder/study.json``: the study, the command line, the time, ``extra`` fields and
    ``sandbox``, what the sandbox of third-party policies enforced here under ``limits``
    (:func:`~leaderboard.sandbox.confine.sandbox_summary`: the Landlock ABI, what it leaves
    unenforced, the limits)."""
    when = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    payload = {
        "study": study,
        "argv": ["spin-leaderboard", *argv],
        "written": when,
        **extra,
        "sandbox": sandbox_summary(limits),
    }
    return atomic_write_text(Path(folder) / MANIFEST, json.dumps(payload, indent=1) + "\n")


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """``folder/study.json`` as a dict (empty when missing or unreadable)."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}
