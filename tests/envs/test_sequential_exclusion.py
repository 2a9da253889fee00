"""The prototype's sequential body exclusion against the plain double loop over pairs.

The grid path (above 64 agents) skips rows and cells that cannot push; each test here
puts those shortcuts at their limits: packs that cascade over many sweeps, agents pushed
out of their cells within a row, and pairs straddling the cells' borders and centre lines.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spin_envs import core, kernels
from spin_envs.config import WorldConfig

from .test_dynamics import random_state, reference_step


def reference_step_sequential(positions, velocities, actions, cfg: WorldConfig):
    """The prototype's step: steps 1–3, then pairs pushed one by one in index order."""
    x, v = reference_step(
        positions, velocities, actions, WorldConfig(n_agents=1, arena_size=cfg.arena_size, exclusion_sweeps=0)
    )
    x, v = x.tolist(), v.tolist()
    gap, side = cfg.min_distance, cfg.arena_size
    for _ in range(cfg.exclusion_sweeps):
        pushed = False
        for i in range(len(x)):
            for j in range(i + 1, len(x)):
                dx, dy = x[i][0] - x[j][0], x[i][1] - x[j][1]
                dist = float(
                    np.hypot(dx, dy)
                )  # C's hypot, as the kernel's (Python's math.hypot can differ in the last bit)
                if 1e-9 < dist < gap - 1e-6:
                    half = 0.5 * (gap - dist) / dist
                    for k, sign in ((i, 1.0), (j, -1.0)):
                        x[k] = [
                            min(max(x[k][0] + sign * half * dx, 0.0), side),
                            min(max(x[k][1] + sign * half * dy, 0.0), side),
                        ]
                        v[k] = [v[k][0] * cfg.push_velocity_factor, v[k][1] * cfg.push_velocity_factor]
                    pushed = True
        if not pushed:
            break
    return np.array(x), np.array(v)


def assert_matches_double_loop(x, v, a, cfg: WorldConfig) -> np.ndarray:
    """One step through the kernel equals the double loop to 1e-12; returns the loop's positions."""
    got_x, got_v = core.step_dynamics(x, v, a, cfg)
    ref_x, ref_v = reference_step_sequential(x, v, a, cfg)
    np.testing.assert_allclose(got_x, ref_x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_v, ref_v, rtol=0, atol=1e-12)
    return ref_x


@pytest.mark.slow
@pytest.mark.parametrize(
    ("n", "side", "sweeps"),
    [(2, 12.0, 3), (5, 15.0, 3), (12, 25.0, 3), (40, 40.0, 3), (40, 30.0, 8), (300, 160.0, 3), (300, 60.0, 8)],
)
def test_sequential_exclusion_matches_the_double_loop(n: int, side: float, sweeps: int) -> None:
    """Crowded states push agents far within one sweep, so the grid path re-takes rows too (side 60)."""
    rng = np.random.default_rng(n + sweeps)
    cfg = WorldConfig(n_agents=1, arena_size=side, exclusion_sweeps=sweeps, exclusion="sequential")
    for _ in range(15 if n < 300 else 2):
        x, v, a = random_state(rng, n, side)
        assert_matches_double_loop(x, v, a, cfg)


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(65, 140),
    density=st.floats(0.002, 0.25),
    sweeps=st.integers(2, 8),
    seed=st.integers(0, 2**32 - 1),
)
def test_sequential_exclusion_settles_quiet_rows_exactly(n: int, density: float, sweeps: int, seed: int) -> None:
    """From the second sweep on, rows whose 3 × 3 cells nothing has moved into are skipped:
    loose to packed swarms over many sweeps, where pushes cascade between neighbouring cells."""
    side = math.sqrt(n / density)
    rng = np.random.default_rng(seed)
    x, v, a = random_state(rng, n, side)
    cfg = WorldConfig(n_agents=1, arena_size=side, exclusion_sweeps=sweeps, exclusion="sequential")
    assert_matches_double_loop(x, v, a, cfg)


def test_sequential_exclusion_follows_an_agent_pushed_out_of_its_cells() -> None:
    """Agent 0 is pushed 7 times to the right within its own row, past the cells its
    candidates came from, into a peer (agent 8) that was out of reach at the row's start."""
    n, side = 100, 160.0  # above the dense scan's size; cells of 8 = 2 x the gap
    x = np.empty((n, 2))
    x[0] = (80.5, 80.5)
    for k in range(1, 8):  # each 0.5 from where agent 0 will be when their pair is visited
        x[k] = (80.5 + 1.75 * (k - 1) - 0.5, 80.5)
    x[8] = (96.2, 80.5)
    rest = np.arange(n - 9)
    x[9:] = np.column_stack([4.0 + 8.0 * (rest % 19), 120.0 + 8.0 * (rest // 19)])
    v, a = np.zeros((n, 2)), np.zeros((n, 5))
    cfg = WorldConfig(n_agents=1, arena_size=side, exclusion="sequential")
    ref_x = assert_matches_double_loop(x, v, a, cfg)
    assert ref_x[0, 0] > 92.0 and ref_x[8, 0] != x[8, 0]  # the far pair was reached and pushed


def test_sequential_exclusion_takes_candidates_again_after_the_last_one() -> None:
    """Agent 0's last candidate pushes it out of the cells its candidates came from, within
    reach of agent 4, which lay outside them: the pair (0, 4) must still be visited."""
    n, side = 100, 160.0
    x = np.empty((n, 2))
    x[0] = (87.5, 80.5)  # room 4.5 to the right; each of the three pushes moves agent 0 by 1.75
    x[1:4] = [(87.0, 80.5), (88.75, 80.5), (90.5, 80.5)]
    x[4] = (96.5, 80.5)
    rest = np.arange(n - 5)
    x[5:] = np.column_stack([4.0 + 8.0 * (rest % 19), 120.0 + 8.0 * (rest // 19)])
    v, a = np.zeros((n, 2)), np.zeros((n, 5))
    for sweeps in (1, 3):
        cfg = WorldConfig(n_agents=1, arena_size=side, exclusion="sequential", exclusion_sweeps=sweeps)
        ref_x = assert_matches_double_loop(x, v, a, cfg)
    assert ref_x[4, 0] != x[4, 0]  # the pair out of the first cells was pushed


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(65, 120),
    spacing=st.floats(0.5, 3.9),
    start=st.floats(0.0, 8.0),
    sweeps=st.integers(1, 4),
    seed=st.integers(0, 2**32 - 1),
)
def test_sequential_exclusion_in_a_line_pack(n: int, spacing: float, start: float, sweeps: int, seed: int) -> None:
    """A row of overlapping agents in shuffled index order: pushes carry agents across cell
    borders within a row, so rows are taken again before, between and after their candidates."""
    rng = np.random.default_rng(seed)
    k = min(n, 30)
    side = 200.0
    x = np.column_stack([4.0 + 8.0 * (np.arange(n) % 24), 120.0 + 8.0 * (np.arange(n) // 24)])
    x[:k] = np.column_stack([60.0 + start + spacing * np.arange(k), np.full(k, 80.5)])[rng.permutation(k)]
    v, a = np.zeros((n, 2)), np.zeros((n, 5))  # standing still: the exclusion alone moves them
    cfg = WorldConfig(n_agents=1, arena_size=side, exclusion="sequential", exclusion_sweeps=sweeps)
    assert_matches_double_loop(x, v, a, cfg)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(
    spread=st.floats(0.05, 2.0),
    sweeps=st.integers(1, 4),
    seed=st.integers(0, 2**32 - 1),
)
def test_sequential_exclusion_across_cell_borders_and_centre_lines(spread: float, sweeps: int, seed: int) -> None:
    """Agents within ``spread`` of the grid's lines every half cell: a row scans only the
    2 × 2 cells on its agent's side of its cell's centre lines, so a pair that straddles a
    border or a centre line by a hair must still be found from either end."""
    n, side = 100, 160.0
    cell = 2.0 * WorldConfig().min_distance * 1.000001  # the grid's cells for n = 100 in 160 × 160
    rng = np.random.default_rng(seed)
    lines = 0.5 * cell * rng.integers(1, int(2 * side / cell), size=(n, 2))
    x = np.clip(lines + rng.uniform(-spread, spread, size=(n, 2)), 0.0, side)
    v, a = np.zeros((n, 2)), np.zeros((n, 5))  # standing still: the exclusion alone moves them
    cfg = WorldConfig(n_agents=1, arena_size=side, exclusion="sequential", exclusion_sweeps=sweeps)
    assert_matches_double_loop(x, v, a, cfg)


@pytest.mark.parametrize("side", [math.inf, math.nan, 0.0, -10.0])
def test_sequential_exclusion_refuses_an_arena_without_a_finite_positive_side(side: float) -> None:
    """The grid's cells are sized from the side: an infinite one left every cell range empty
    (nothing pushed above 64 agents), a negative one indexed out of bounds."""
    x = np.random.default_rng(0).uniform(0.0, 50.0, size=(1, 100, 2))
    with pytest.raises(ValueError, match="side must be finite and > 0"):
        kernels.exclusion_sequential(x, np.zeros_like(x), 4.0, 0.6, side, 3)
