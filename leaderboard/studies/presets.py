"""``--preset full``: each study's grid with enough seeds for intervals that separate the methods.

The paper's studies (``--preset default``, the grids of :data:`leaderboard.studies.sweeps.DEFAULTS`)
use 3 or 5 seeds: enough to reproduce its tables, not to tell apart methods closer than a few
per-seed standard deviations (docs/leaderboard.md, "How many seeds a claim needs"). The full
presets keep each study's grid and raise the seeds:

| study | seeds | grid (as the default) | episodes with the 5 default methods |
|---|---:|---|---:|
| ``run`` | 50 | 3 scenarios, N = 10 | 750 |
| ``stress`` | 30 | 3 scenarios, N = 25, 50, 75, 100 | 1,800 |
| ``robustness`` | 30 | Tracking, MultiGoal; 9 noise or dropout levels | 2,700 |
| ``scaling`` | 30 | 3 scenarios, N = 4, 8, 10, 16, 25, 32 | 2,700 |

(A default method that cannot be built for a cell is left out with a note, and the episodes
run are then fewer.) The ablation's presets are :data:`leaderboard.studies.ablation.PRESETS`. Flags given with
a preset (``--seeds``, ``--n``, …) apply on top of it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

from leaderboard.studies.sweeps import DEFAULTS, SweepConfig

__all__ = ["FULL_SEEDS", "PRESET_STUDIES", "PRESETS", "preset_config"]

#: Seeds of ``--preset full`` per study: 50 for Table 1, where the closest pairs need them
#: (SPIN and APF on MultiGoal separate only there), 30 elsewhere.
FULL_SEEDS: Mapping[str, int] = {"run": 50, "stress": 30, "robustness": 30, "scaling": 30}
#: The studies that take ``--preset default|full``.
PRESET_STUDIES: tuple[str, ...] = tuple(FULL_SEEDS)
PRESETS: tuple[str, ...] = ("default", "full")


def preset_config(study: str, preset: str | None) -> SweepConfig:
    """The grid of ``study`` under ``preset`` (``None`` or ``"default"``: the paper's).

    Raises:
        ValueError: naming the preset or the study when the pair does not exist.
    """
    if preset in (None, "default"):
        return DEFAULTS[study]
    if preset != "full":
        raise ValueError(f"preset={preset!r} is invalid: expected one of {list(PRESETS)}")
    if study not in FULL_SEEDS:
        raise ValueError(f"study={study!r} has no full preset: expected one of {list(PRESET_STUDIES)}")
    return replace(DEFAULTS[study], seeds=tuple(range(FULL_SEEDS[study])))
