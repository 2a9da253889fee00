"""``spin/Coverage-v0``: the paper's "Dispersion / Area Coverage"."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from spin_envs.config import CoverageConfig
from spin_envs.env import SwarmEnv
from spin_envs.kernels import nearest_two
from spin_envs.scenarios.base import COMMON_DOC, FloatArray, MetricInfo, Scenario, Task

#: Cells per axis of the occupancy histogram behind the spatial entropy.
ENTROPY_BINS = 10


def spatial_entropy(
    positions: FloatArray, arena_size: float, bins: int = ENTROPY_BINS, alive: NDArray[np.bool_] | None = None
) -> FloatArray:
    """Normalised Shannon entropy ``(E,)`` of each copy's occupancy histogram.

    The arena is cut into ``bins × bins`` equal cells; agent ``i`` lies in cell
    ``floor(x_i · bins / L)`` per axis, clipped to ``[0, bins − 1]`` so that agents on the far
    wall go in the last cell. The entropy (nats) is divided by ``ln(bins²)``, so ``N`` agents
    score at most ``ln(min(N, bins²)) / ln(bins²)``.

    Args:
        positions: ``(E, N, 2)``.
        arena_size: Side ``L`` of the arena.
        bins: Cells per axis.
        alive: Optional ``(E, N)`` mask: the histogram of the surviving agents only (NaN for
            a copy with none).
    """
    e = positions.shape[0]
    n: Any = positions.shape[1] if alive is None else alive.sum(axis=1, keepdims=True)
    cell = np.clip(np.floor(positions * (bins / arena_size)).astype(np.int64), 0, bins - 1)
    flat = cell[..., 0] * bins + cell[..., 1] + (bins * bins) * np.arange(e)[:, None]
    weights = None if alive is None else alive.ravel().astype(np.float64)
    counts = np.bincount(flat.ravel(), weights=weights, minlength=e * bins * bins).reshape(e, bins * bins)
    counts = counts.astype(np.float64)
    if alive is not None:
        some = np.maximum(n, 1)
        entropy = np.log(some[:, 0]) - np.sum((counts / some) * np.log(np.where(counts > 0, counts, 1.0)), axis=1)
        masked: FloatArray = np.maximum(entropy, 0.0) / np.log(bins * bins)
        masked[n[:, 0] == 0] = np.nan
        return masked
    # H = ln N − Σ (c/N) ln c: exact for the two extremes (ln c = 0 when every agent has its
    # own cell; c/N = 1 when all share one), where −Σ p ln p would be off by rounding.
    safe = np.where(counts > 0, counts, 1.0)
    entropy = np.log(n) - np.sum((counts / n) * np.log(safe), axis=1)
    result: FloatArray = np.maximum(entropy, 0.0) / np.log(bins * bins)
    return result


class Coverage(Scenario[CoverageConfig]):
    """9 anchors at the centres of the 3×3 cells tiling ``[14, 86]²`` (26, 50, 74 per axis),
    in random order, each jittered by ``U[−6, 6]²``.

    The primary metric is the spatial entropy of the agents' 10×10 occupancy histogram,
    normalised by ``ln 100`` (higher is better). Shaped reward: ``−√H_t / (10·s)`` with
    ``H_t`` the Lloyd coverage cost (mean squared distance from a ``16×16`` lattice of arena
    points to the nearest agent), ``s = L/100``; shared by every agent. The entropy
    saturates at ``ln N / ln 100`` and is flat almost everywhere, so it is a poor learning
    signal; ``H`` is smooth and has the same goal. Per-agent credit is the difference
    reward ``R − R_{−i} ≥ 0`` (the coverage that only agent ``i`` provides).
    """

    name = "coverage"
    config_cls = CoverageConfig
    metric = MetricInfo("spatial_entropy", "Dispersion", "spatial entropy", "max", column="Disp. ent.", short="entropy")
    target_kind = "anchor"
    column_prefix = "cover"

    def n_targets(self, cfg: CoverageConfig) -> int:
        return 9

    def sample_task(self, rng: np.random.Generator, cfg: CoverageConfig) -> Task:
        s = cfg.scale
        # Cell centres (26, 50, 74 for the default grid), in random order, as in the
        # prototype's recorded traces.
        axis = (cfg.grid_low + (np.arange(3) + 0.5) * (cfg.grid_high - cfg.grid_low) / 3) * s
        cells = np.array([[x, y] for y in axis for x in axis])
        order = rng.permutation(9)
        return {"targets": cells[order] + rng.uniform(-cfg.jitter * s, cfg.jitter * s, size=(9, 2))}

    def task_metric(self, positions: FloatArray, targets: FloatArray, cfg: CoverageConfig) -> FloatArray:
        return spatial_entropy(positions, cfg.arena_size)

    def lloyd_cost(self, positions: FloatArray, cfg: CoverageConfig) -> FloatArray:
        """Lloyd coverage cost ``H`` ``(E,)``: mean squared lattice-to-nearest-agent distance."""
        first, _, _ = nearest_two(self.lattice(cfg), positions)
        result: FloatArray = first.mean(axis=1)
        return result

    def reward(self, positions: FloatArray, targets: FloatArray, cfg: CoverageConfig) -> FloatArray:
        return -np.sqrt(self.lloyd_cost(positions, cfg)) / (10.0 * cfg.scale)

    # Under attrition: one masked pass over every copy instead of one call per survivor count.
    def survivor_metric(
        self, positions: FloatArray, targets: FloatArray, alive: NDArray[np.bool_], cfg: CoverageConfig
    ) -> FloatArray:
        if alive.all():
            return self.task_metric(positions, targets, cfg)
        return spatial_entropy(positions, cfg.arena_size, alive=alive)

    def survivor_reward(
        self, positions: FloatArray, targets: FloatArray, alive: NDArray[np.bool_], cfg: CoverageConfig
    ) -> FloatArray:
        if alive.all():
            return self.reward(positions, targets, cfg)
        # A failed agent infinitely far away is nobody's nearest lattice point's agent.
        away = np.where(alive[..., None], positions, np.inf)
        reward = self.reward(away, targets, cfg)
        result: FloatArray = np.where(alive.any(axis=1), reward, 0.0)
        return result

    def agent_credit(
        self, positions: FloatArray, targets: FloatArray, team_reward: FloatArray, cfg: CoverageConfig
    ) -> FloatArray:
        e, n = positions.shape[0], positions.shape[1]
        if n < 2:
            return np.repeat(team_reward[:, None], n, axis=1)
        lattice = self.lattice(cfg)
        first, second, owner = nearest_two(lattice, positions)
        h = first.mean(axis=1)
        # Without agent i, its lattice points fall to their second-nearest agent.
        flat = owner + n * np.arange(e)[:, None]
        gain = np.bincount(flat.ravel(), weights=(second - first).ravel(), minlength=e * n).reshape(e, n)
        h_without = h[:, None] + gain / len(lattice)
        result: FloatArray = (np.sqrt(h_without) - np.sqrt(h)[:, None]) / (10.0 * cfg.scale)  # R − R_{−i} >= 0
        return result


class CoverageEnv(SwarmEnv):
    __doc__ = "    # Coverage (`spin/Coverage-v0`)\n\n    " + (Coverage.__doc__ or "") + COMMON_DOC
    scenario = Coverage()
    metadata = {**SwarmEnv.metadata, "name": "spin_coverage_v0"}


def parallel_env(**kwargs: Any) -> CoverageEnv:
    """Create the parallel env (PettingZoo convention)."""
    return CoverageEnv(**kwargs)
