"""The compiled nearest-point search and action check against their plain NumPy forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spin_envs import kernels
from spin_envs.scenarios.base import nearest_points
from spin_envs.validation import check_actions


@settings(max_examples=60, deadline=None)
@given(
    e=st.integers(1, 3),
    n=st.integers(1, 40),
    m=st.integers(1, 9),
    seed=st.integers(0, 2**31),
    grid=st.booleans(),
)
def test_nearest_points_match_numpy(e: int, n: int, m: int, seed: int, grid: bool) -> None:
    rng = np.random.default_rng(seed)
    if grid:  # integer coordinates: many exact ties, which go to the lower point index
        pos = rng.integers(0, 5, (e, n, 2)).astype(float)
        pts = rng.integers(0, 5, (e, m, 2)).astype(float)
    else:
        pos, pts = rng.uniform(0, 100, (e, n, 2)), rng.uniform(0, 100, (e, m, 2))
    diff = pos[:, :, None, :] - pts[:, None, :, :]
    d = np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1])
    dist, owner = nearest_points(pos, pts)
    np.testing.assert_array_equal(dist, d.min(axis=2))  # bit for bit
    np.testing.assert_array_equal(owner, d.argmin(axis=2))


def test_nearest_points_keep_leading_shape() -> None:
    pos, pts = np.zeros((4, 2)), np.array([[3.0, 4.0]])
    dist, owner = nearest_points(pos, pts)
    assert dist.shape == (4,) and owner.shape == (4,)
    np.testing.assert_array_equal(dist, 5.0)


@pytest.mark.parametrize(
    ("value", "status"), [(0.5, 0), (1.0, 0), (0.0, 0), (1.5, 2), (-0.1, 2), (np.nan, 1), (np.inf, 1), (-np.inf, 1)]
)
def test_action_status_names_the_first_bad_row(value: float, status: int) -> None:
    a = np.full((2, 3, 5), 0.5)
    a[1, 2, 4] = value
    assert kernels.action_status(a) == ((status, 1, 2) if status else (0, 0, 0))


def test_action_status_prefers_non_finite_over_out_of_range() -> None:
    a = np.full((1, 4, 5), 0.5)
    a[0, 0, 1] = 2.0
    a[0, 3, 0] = np.nan
    assert kernels.action_status(a) == (1, 0, 3)
    with pytest.raises(ValueError, match="agent_3 contains NaN"):
        check_actions(a, 1, 4, strict=False)
    a[0, 3, 0] = 0.5
    with pytest.raises(ValueError, match=r"copy 0, agent_0 is \[0.5, 2.0"):
        check_actions(a, 1, 4, strict=True)
    np.testing.assert_array_equal(check_actions(a, 1, 4, strict=False)[0, 0], [0.5, 1.0, 0.5, 0.5, 0.5])
