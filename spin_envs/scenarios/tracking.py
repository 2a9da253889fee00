"""``spin/Tracking-v0``: the swarm follows one target on an oscillatory path."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from spin_envs.config import TrackingConfig
from spin_envs.env import SwarmEnv
from spin_envs.scenarios.base import (
    COMMON_DOC,
    FloatArray,
    MetricInfo,
    Scenario,
    Task,
    nearest_distances,
    survivor_mean,
)


class Tracking(Scenario[TrackingConfig]):
    """One target on ``clip(c + (A_x sin(ω_x t + φ), A_y cos(ω_y t + φ/2)), 10, 90)``.

    The primary metric is the mean agent–target distance (lower is better). Shaped reward:
    ``−D_t / (10·s)``, where ``D_t`` is that distance after the step and ``s = L/100``;
    every agent receives the same team reward.
    """

    name = "tracking"
    config_cls = TrackingConfig
    metric = MetricInfo(
        "mean_distance",
        "Tracking",
        "mean target distance",
        "min",
        "arena units",
        column="Track dist.",
        short="dist",
        of_distances=True,
    )
    target_kind = "target"
    column_prefix = "track"

    def n_targets(self, cfg: TrackingConfig) -> int:
        return 1

    def sample_task(self, rng: np.random.Generator, cfg: TrackingConfig) -> Task:
        s = cfg.scale
        center = rng.uniform(cfg.center_low * s, cfg.center_high * s, size=2)
        amplitude = rng.uniform(cfg.amplitude_low * s, cfg.amplitude_high * s, size=2)
        phase = float(rng.uniform(0.0, 2.0 * np.pi))
        return {"center": center, "amplitude": amplitude, "phase": np.float64(phase)}

    @staticmethod
    def _offset(task: Task, t: NDArray[np.int64], cfg: TrackingConfig) -> FloatArray:
        """``(E, 2)`` offset of the path from its centre at steps ``t`` ``(E,)``."""
        a, phi = np.asarray(task["amplitude"]), np.asarray(task["phase"])
        out = np.empty(np.broadcast_shapes(a.shape, np.shape(t) + (2,)))
        out[..., 0] = a[..., 0] * np.sin(cfg.omega_x * t + phi)
        out[..., 1] = a[..., 1] * np.cos(cfg.omega_y * t + phi / 2.0)
        return out

    def task_from_targets(self, targets: FloatArray, task: Task, cfg: TrackingConfig) -> Task:
        # Keep the sampled amplitudes and phase; shift the centre so that the path
        # passes through the given target at t = 0.
        offset = self._offset(task, np.zeros((), dtype=np.int64), cfg)
        return {**task, "center": np.asarray(targets, dtype=np.float64).reshape(2) - offset}

    def targets_at(self, task: Task, t: NDArray[np.int64], cfg: TrackingConfig) -> FloatArray:
        s = cfg.scale
        point = task["center"] + self._offset(task, t, cfg)
        # ndarray.clip in place: half the cost of np.clip on the tiny arrays of a step
        point.clip(cfg.clip_low * s, cfg.clip_high * s, out=point)
        result: FloatArray = point[..., None, :]
        return result

    def task_metric(self, positions: FloatArray, targets: FloatArray, cfg: TrackingConfig) -> FloatArray:
        result: FloatArray = nearest_distances(positions, targets).mean(axis=-1)
        return result

    def reward(self, positions: FloatArray, targets: FloatArray, cfg: TrackingConfig) -> FloatArray:
        return -self.task_metric(positions, targets, cfg) / (10.0 * cfg.scale)

    # Under attrition: one masked pass over every copy instead of one call per survivor count.
    def survivor_metric(
        self, positions: FloatArray, targets: FloatArray, alive: NDArray[np.bool_], cfg: TrackingConfig
    ) -> FloatArray:
        if alive.all():
            return self.task_metric(positions, targets, cfg)
        return survivor_mean(nearest_distances(positions, targets), alive)

    def survivor_reward(
        self, positions: FloatArray, targets: FloatArray, alive: NDArray[np.bool_], cfg: TrackingConfig
    ) -> FloatArray:
        if alive.all():
            return self.reward(positions, targets, cfg)
        mean = survivor_mean(nearest_distances(positions, targets), alive, empty=0.0)
        result: FloatArray = -mean / (10.0 * cfg.scale)
        return result


class TrackingEnv(SwarmEnv):
    __doc__ = "    # Tracking (`spin/Tracking-v0`)\n\n    " + (Tracking.__doc__ or "") + COMMON_DOC
    scenario = Tracking()
    metadata = {**SwarmEnv.metadata, "name": "spin_tracking_v0"}


def parallel_env(**kwargs: Any) -> TrackingEnv:
    """Create the parallel env (PettingZoo convention)."""
    return TrackingEnv(**kwargs)
