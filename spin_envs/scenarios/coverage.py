"""``spin/Coverage-v0``: the paper's "Dispersion / Area Coverage"."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from spin_envs.config import CoverageConfig
from spin_envs.env import SwarmEnv
from spin_envs.scenarios.base import COMMON_DOC, FloatArray, Scenario


def occupancy_entropy(positions: FloatArray, arena_size: float, bins: int = 10) -> float:
    """Entropy of the ``bins × bins`` occupancy histogram divided by ``ln(bins²)``."""
    cell = np.clip((positions / arena_size * bins).astype(np.int64), 0, bins - 1)
    counts = np.bincount(cell[:, 0] * bins + cell[:, 1], minlength=bins * bins)
    p = counts[counts > 0] / len(positions)
    return float(-(p * np.log(p)).sum() / np.log(bins * bins))


class Coverage(Scenario):
    """9 anchors at the centres of the 3×3 cells tiling ``[14, 86]²`` (26, 50, 74 per axis),
    in random order, each jittered by ``U[−6, 6]²``.

    The primary metric is the spatial entropy of SPEC §4. Shaped reward:
    ``−√H_t / (10·s)`` with ``H_t`` the Lloyd coverage cost (mean squared distance from
    a ``16×16`` lattice of arena points to the nearest agent), ``s = L/100``; shared by
    every agent. The entropy saturates at ``ln N / ln 100`` and is flat almost
    everywhere, so it is a poor learning signal; ``H`` is smooth and has the same goal.
    """

    name = "coverage"
    config_cls = CoverageConfig

    def n_targets(self, cfg: CoverageConfig) -> int:
        return 9

    def sample_task(self, rng: np.random.Generator, cfg: CoverageConfig) -> dict[str, Any]:
        s = cfg.scale
        # Cell centres (26, 50, 74 for the default grid), in random order, as in the
        # prototype's recorded traces.
        axis = (cfg.grid_low + (np.arange(3) + 0.5) * (cfg.grid_high - cfg.grid_low) / 3) * s
        cells = np.array([[x, y] for y in axis for x in axis])
        order = rng.permutation(9)
        return {"targets": cells[order] + rng.uniform(-cfg.jitter * s, cfg.jitter * s, size=(9, 2))}

    def task_metric(self, positions: FloatArray, targets: FloatArray, cfg: CoverageConfig) -> float:
        return occupancy_entropy(positions, cfg.arena_size)

    def reward(self, positions: FloatArray, targets: FloatArray, cfg: CoverageConfig) -> float:
        axis = np.linspace(0.0, cfg.arena_size, cfg.lloyd_lattice)
        lattice = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
        dist, _ = cKDTree(positions).query(lattice, k=1)
        return -float(np.sqrt(np.mean(dist**2))) / (10.0 * cfg.scale)


class CoverageEnv(SwarmEnv):
    __doc__ = "    # Coverage (`spin/Coverage-v0`)\n\n    " + (Coverage.__doc__ or "") + COMMON_DOC
    scenario = Coverage()
    metadata = {**SwarmEnv.metadata, "name": "spin_coverage_v0"}


def parallel_env(**kwargs):
    """Create the parallel env (PettingZoo convention)."""
    return CoverageEnv(**kwargs)
