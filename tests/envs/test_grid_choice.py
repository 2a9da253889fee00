"""The pair kernels' ``grid`` argument: the same result either way, and small swarms never compile the grid.

``grid=None`` scans every pair and ``grid=True`` searches a cell grid; ``grid_for(N)``
chooses the scan up to ``DENSE_MAX`` agents. ``None`` is a type of its own to numba, so a
run of small swarms compiles the kernels without the grid's code (a shorter first compile).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from spin_envs.kernels import DENSE_MAX, grid_for
from spin_envs.kernels.observe import nearest_peers, observe
from spin_envs.kernels.sequential import exclusion_sequential


def test_grid_for_scans_up_to_dense_max_and_grids_above() -> None:
    assert grid_for(1) is None and grid_for(DENSE_MAX) is None
    assert grid_for(DENSE_MAX + 1) is True


def _crowd(e: int, n: int, side: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, side, (e, n, 2))
    pos[:, 1] = pos[:, 0] + 0.5  # a pair inside the exclusion gap in every copy
    return pos, rng.normal(0.0, 1.0, (e, n, 2))


@pytest.mark.parametrize("n", [2, 10, DENSE_MAX, DENSE_MAX + 1, 150])
def test_the_scan_and_the_grid_give_the_same_peers_observations_and_pushes(n: int) -> None:
    side = 30.0 * np.sqrt(n)
    pos, vel = _crowd(3, n, side, n)
    tgt = np.random.default_rng(1).uniform(0.0, side, (3, 2, 2))
    results = []
    for grid in (None, True):
        index, mask = np.empty((3, n, 6), np.int64), np.empty((3, n, 6), np.bool_)
        nearest_peers(pos, 20.0, 6, side, index, mask, grid)
        obs = np.empty((3, n, 4 + 4 + 18), np.float32)
        observe(pos, vel, tgt, 20.0, 6, side, np.empty((0, 0, 2)), obs, grid)
        p, v = pos.copy(), vel.copy()
        exclusion_sequential(p, v, 4.0, 0.6, side, 3, grid)
        results.append((index, mask, obs, p, v))
    assert results[0][1].any()  # some agent has a peer
    assert not np.array_equal(results[0][3], pos)  # the close pair was pushed
    for dense, gridded in zip(*results, strict=True):
        np.testing.assert_array_equal(dense, gridded)


@pytest.mark.slow  # a fresh process, where nothing else has compiled a kernel yet
def test_a_small_swarm_compiles_the_kernels_without_the_grid() -> None:
    code = (
        "import numpy as np, spin_envs\n"
        "from spin_envs import kernels\n"
        "env = spin_envs.make_vec('tracking', num_envs=2, n_agents=10)\n"
        "env.reset(seed=0)\n"
        "env.step(np.zeros((2, 10, 5), np.float32))\n"
        "for kernel in (kernels.observe, kernels.exclusion_sequential):\n"
        "    print(kernel.__name__, [str(sig[-1]) for sig in kernel.signatures])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split("\n")[:2] == ["observe ['none']", "exclusion_sequential ['none']"], done.stdout
