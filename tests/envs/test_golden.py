"""The world step and the scenario layouts against the prototype's recorded traces.

``tests/data/golden_prototype_n10.npz`` holds, for every scenario × policy × trial, the
state before each of 120 steps (and the final one), the targets at each step and the
action taken (see the reference README). The prototype resolves overlaps pair by pair
in index order, as ``exclusion="sequential"`` (the default) does: every recorded step is
reproduced. ``exclusion="vectorized"`` sweeps all pairs at once (Jacobi), so it agrees to
rounding on steps where nothing overlaps after the move and only loosely on the others.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from spin_envs import core
from spin_envs.config import CoverageConfig, MultiGoalConfig, TrackingConfig, WorldConfig
from spin_envs.scenarios.coverage import Coverage
from spin_envs.scenarios.multigoal import MultiGoal
from spin_envs.scenarios.tracking import Tracking

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden_prototype_n10.npz"
#: Measured over all 3240 recorded steps (docs/envs.md): overlap-free steps agree to 1.4e-14;
#: on steps with an overlap the largest deviations are 0.64 (position) and 1.03 (velocity).
EXACT = 1e-9
#: The sequential exclusion reproduces every recorded step; measured worst 2.1e-6 (the
#: recorded states carry that much rounding).
SEQUENTIAL_EXACT = 1e-5
LOOSE_POSITION, LOOSE_VELOCITY = 1.0, 1.5
#: Penetration allowed after a step (tests/envs/test_dynamics.py::STEP_TOLERANCE).
STEP_TOLERANCE = 1.0


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(GOLDEN) as data:
        return {k: data[k] for k in data.files}


def trace_names(golden: dict[str, np.ndarray]) -> list[str]:
    return sorted(k[: -len("_actions")] for k in golden if k.endswith("_actions"))


def test_every_trace_is_present(golden: dict[str, np.ndarray]) -> None:
    names = trace_names(golden)
    assert len(names) == 27
    for name in names:
        assert golden[name + "_positions"].shape == (121, 10, 2)
        assert golden[name + "_actions"].shape == (120, 10, 5)


def test_sequential_exclusion_reproduces_every_recorded_step(golden: dict[str, np.ndarray]) -> None:
    cfg = WorldConfig()
    assert cfg.exclusion == "sequential"
    worst, steps = 0.0, 0
    for name in trace_names(golden):
        pos, vel, act = golden[name + "_positions"], golden[name + "_velocities"], golden[name + "_actions"]
        for t in range(120):
            x, v = core.step_dynamics(pos[t], vel[t], act[t], cfg)
            worst = max(worst, float(np.abs(x - pos[t + 1]).max()), float(np.abs(v - vel[t + 1]).max()))
            steps += 1
    assert steps == 3240
    assert worst < SEQUENTIAL_EXACT


@pytest.mark.slow
def test_vectorized_step_dynamics_against_the_prototype(golden: dict[str, np.ndarray]) -> None:
    cfg, no_exclusion = WorldConfig(exclusion="vectorized"), WorldConfig(exclusion_sweeps=0)
    free = overlap = 0
    worst_free = worst_pos = worst_vel = 0.0
    for name in trace_names(golden):
        pos, vel, act = golden[name + "_positions"], golden[name + "_velocities"], golden[name + "_actions"]
        for t in range(120):
            x, v = core.step_dynamics(pos[t], vel[t], act[t], cfg)
            moved, _ = core.step_dynamics(pos[t], vel[t], act[t], no_exclusion)
            dx, dv = np.abs(x - pos[t + 1]).max(), np.abs(v - vel[t + 1]).max()
            if len(core.overlapping_pairs(moved, cfg.min_distance)) == 0:
                free += 1
                worst_free = max(worst_free, dx, dv)
                assert dx <= EXACT and dv <= EXACT, (name, t, dx, dv)
            else:
                overlap += 1
                worst_pos, worst_vel = max(worst_pos, dx), max(worst_vel, dv)
                assert dx < LOOSE_POSITION and dv < LOOSE_VELOCITY, (name, t, dx, dv)
                assert ((x >= 0) & (x <= 100)).all()
                assert (np.linalg.norm(v, axis=1) <= 2.6 + 1e-12).all()
                d = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.diag(np.full(10, np.inf))
                assert d.min() >= 4.0 - STEP_TOLERANCE
    # The split measured when these tests were written; a change means the dynamics changed.
    assert (free, overlap) == (2001, 1239)
    assert worst_free < 1e-13


def fit_tracking_path(targets: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares fit of ``clip(c + (A_x sin(0.05t + φ), A_y cos(0.037t + φ/2)), 10, 90)``, t = step index."""
    t = np.arange(len(targets))

    def residual(p: np.ndarray) -> np.ndarray:
        path = np.stack([p[2] * np.sin(0.05 * t + p[4]), p[3] * np.cos(0.037 * t + p[4] / 2)], axis=1)
        return (np.clip(p[:2] + path, 10.0, 90.0) - targets).ravel()

    best = None
    for phase in np.linspace(0.0, 4 * np.pi, 9, endpoint=False):
        fit = least_squares(residual, x0=[50.0, 50.0, 12.0, 12.0, phase], xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if best is None or fit.cost < best.cost:
            best = fit
    return best.x, float(np.abs(best.fun).max())


@pytest.mark.slow
def test_tracking_target_path_and_time_index(golden: dict[str, np.ndarray]) -> None:
    cfg = TrackingConfig()
    for name in trace_names(golden):
        if not name.startswith("tracking"):
            continue
        recorded = golden[name + "_targets"][:, 0]
        params, residual = fit_tracking_path(recorded)
        assert residual < 1e-6, name
        centre, amplitude, phase = params[:2], params[2:4], params[4] % (4 * np.pi)
        assert (cfg.center_low <= centre).all() and (centre <= cfg.center_high).all()
        assert (cfg.amplitude_low <= np.abs(amplitude)).all() and (np.abs(amplitude) <= cfg.amplitude_high).all()
        # The env's path with these parameters is the recorded one, step for step: the
        # target observed before step t is target(t).
        task = {"center": centre, "amplitude": amplitude, "phase": phase}
        path = np.array([Tracking().targets_at(task, t, cfg)[0] for t in range(121)])
        np.testing.assert_allclose(path, recorded, atol=1e-6)


def match_cells(points: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest cell centre of each point (Chebyshev distance) and that distance."""
    d = np.abs(points[:, None, :] - centres[None, :, :]).max(axis=-1)
    return d.argmin(axis=1), d.min(axis=1)


def test_coverage_anchors_follow_the_recorded_layout(golden: dict[str, np.ndarray]) -> None:
    axis = np.array([26.0, 50.0, 74.0])
    centres = np.array([[x, y] for y in axis for x in axis])
    for name in trace_names(golden):
        if name.startswith("coverage"):
            anchors = golden[name + "_targets"]
            assert (anchors == anchors[0]).all()  # static
            cell, off = match_cells(anchors[0], centres)
            assert sorted(cell) == list(range(9)) and (off <= 6.0).all()
    orders = set()
    for seed in range(40):
        anchors = Coverage().sample_task(np.random.default_rng(seed), CoverageConfig())["targets"]
        cell, off = match_cells(anchors, centres)
        assert sorted(cell) == list(range(9)) and (off <= 6.0).all()
        orders.add(tuple(cell))
    assert len(orders) > 30  # random order, as recorded


def test_multigoal_goals_follow_the_recorded_layout(golden: dict[str, np.ndarray]) -> None:
    axis = np.array([33.0, 67.0])
    centres = np.array([[x, y] for y in axis for x in axis])
    for name in trace_names(golden):
        if name.startswith("multi_goal"):
            goals = golden[name + "_targets"]
            assert (goals == goals[0]).all()
            cell, off = match_cells(goals[0], centres)
            assert len(set(cell)) == 3 and (off <= 5.0).all()
    orders = set()
    for seed in range(300):
        goals = MultiGoal().sample_task(np.random.default_rng(seed), MultiGoalConfig())["targets"]
        cell, off = match_cells(goals, centres)
        assert len(set(cell)) == 3 and (off <= 5.0).all()
        orders.add(tuple(cell))
    assert len(orders) == 24  # every ordered choice of 3 of the 4 cells


def test_recorded_starts_are_valid(golden: dict[str, np.ndarray]) -> None:
    for name in trace_names(golden):
        x0, v0 = golden[name + "_positions"][0], golden[name + "_velocities"][0]
        assert ((x0 >= 2) & (x0 <= 98)).all() and (v0 == 0).all()
        d = np.linalg.norm(x0[:, None] - x0[None], axis=-1) + np.diag(np.full(10, np.inf))
        assert d.min() >= 4.0
