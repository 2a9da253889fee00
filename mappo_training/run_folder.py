"""A training run's folder: the CSV logs kept across resumes, and the checks that protect it.

A fresh run refuses a folder that holds anything (it would overwrite the checkpoint and
the logs); a resume must continue the run as it was configured, with only a larger
``total_frames`` or another ``device``.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from mappo_training.checkpoint import CheckpointError
from mappo_training.config import TrainConfig


class CsvLog:
    """Append rows to a CSV; on resume, rows past the resumed iteration are dropped."""

    def __init__(self, path: Path, fields: tuple[str, ...], keep_until: int) -> None:
        self.path, self.fields = path, fields
        rows: list[dict[str, str]] = []
        if keep_until > 0 and path.exists():
            with path.open(newline="") as fh:
                rows = [r for r in csv.DictReader(fh) if int(r["iteration"]) <= keep_until]
        with path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)

    def write(self, row: dict[str, Any]) -> None:
        with self.path.open("a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=self.fields, extrasaction="ignore").writerow(
                {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}
            )


class RunFolderError(CheckpointError):
    """Training would damage a run folder, or a resume would not continue the run in it."""


def require_empty(out_dir: Path) -> None:
    """Refuse to start a fresh run where it would overwrite files (before anything is written)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise RunFolderError(f"out_dir {out_dir} is a file, not a folder")
    entries = sorted(p.name for p in out_dir.iterdir()) if out_dir.is_dir() else []
    if entries:
        shown = ", ".join(entries[:5]) + (", ..." if len(entries) > 5 else "")
        raise RunFolderError(
            f"out_dir {out_dir} is not empty ({shown}); a new run would overwrite its checkpoint and logs. "
            "Continue the run there with resume (--resume), or train into a new or empty folder"
        )


#: Fields a resume may change: how long the run goes, and where its learner runs (not what it learns).
RESUMABLE_CHANGES = ("total_frames", "device")


def resumed_config(saved: TrainConfig, config: TrainConfig, where: Path, done_iterations: int) -> TrainConfig:
    """``saved`` with the new ``total_frames`` and ``device``; any other difference from ``config`` is refused."""
    if saved.scenario != config.scenario:
        raise RunFolderError(f"{where} is a {saved.scenario} run; cannot resume it as {config.scenario}")
    asked, have = config.to_dict(), saved.to_dict()
    differ = [k for k in have if k not in RESUMABLE_CHANGES and asked[k] != have[k]]
    if differ:
        changes = ", ".join(f"{k}={asked[k]!r} (the run has {have[k]!r})" for k in differ)
        raise RunFolderError(
            f"{where}: resume continues that run as it was configured and cannot change {changes}; "
            "start a new run in another folder instead"
        )
    target = saved.replace(total_frames=config.total_frames, device=config.device)
    if target.n_iterations < done_iterations:
        raise RunFolderError(
            f"{where} has done {done_iterations} iterations ({done_iterations * saved.frames_per_batch} frames); "
            f"total_frames={config.total_frames} is below that and a run cannot be shortened: ask for at least "
            f"{done_iterations * saved.frames_per_batch} frames"
        )
    return target
