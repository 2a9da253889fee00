"""``spin/Tracking-v0``: the swarm follows one target on an oscillatory path."""

from __future__ import annotations

from typing import Any

import numpy as np

from spin_envs.config import TrackingConfig
from spin_envs.env import SwarmEnv
from spin_envs.scenarios.base import COMMON_DOC, FloatArray, Scenario, nearest_distances


class Tracking(Scenario):
    """One target on ``clip(c + (A_x sin(ω_x t + φ), A_y cos(ω_y t + φ/2)), 10, 90)``.

    Shaped reward: ``−D_t / (10·s)``, where ``D_t`` is the mean agent–target distance
    after the step and ``s = L/100``; every agent receives the same team reward.
    """

    name = "tracking"
    config_cls = TrackingConfig

    def n_targets(self, cfg: TrackingConfig) -> int:
        return 1

    def sample_task(self, rng: np.random.Generator, cfg: TrackingConfig) -> dict[str, Any]:
        s = cfg.scale
        center = rng.uniform(cfg.center_low * s, cfg.center_high * s, size=2)
        amplitude = rng.uniform(cfg.amplitude_low * s, cfg.amplitude_high * s, size=2)
        phase = float(rng.uniform(0.0, 2.0 * np.pi))
        return {"center": center, "amplitude": amplitude, "phase": phase}

    def _offset(self, task: dict[str, Any], t: int, cfg: TrackingConfig) -> FloatArray:
        a, phi = task["amplitude"], task["phase"]
        return np.array([a[0] * np.sin(cfg.omega_x * t + phi), a[1] * np.cos(cfg.omega_y * t + phi / 2.0)])

    def task_from_targets(self, targets: FloatArray, task: dict[str, Any], cfg: TrackingConfig) -> dict[str, Any]:
        # Keep the sampled amplitudes and phase; shift the centre so that the path
        # passes through the given target at t = 0.
        center = np.asarray(targets, dtype=np.float64).reshape(2) - self._offset(task, 0, cfg)
        return {**task, "center": center}

    def targets_at(self, task: dict[str, Any], t: int, cfg: TrackingConfig) -> FloatArray:
        s = cfg.scale
        point = np.clip(task["center"] + self._offset(task, t, cfg), cfg.clip_low * s, cfg.clip_high * s)
        return point[None, :]

    def task_metric(self, positions: FloatArray, targets: FloatArray, cfg: TrackingConfig) -> float:
        return float(nearest_distances(positions, targets).mean())

    def reward(self, positions: FloatArray, targets: FloatArray, cfg: TrackingConfig) -> float:
        return -self.task_metric(positions, targets, cfg) / (10.0 * cfg.scale)


class TrackingEnv(SwarmEnv):
    __doc__ = "    # Tracking (`spin/Tracking-v0`)\n\n    " + (Tracking.__doc__ or "") + COMMON_DOC
    scenario = Tracking()
    metadata = {**SwarmEnv.metadata, "name": "spin_tracking_v0"}


def parallel_env(**kwargs):
    """Create the parallel env (PettingZoo convention)."""
    return TrackingEnv(**kwargs)
