"""Observation noise and dropout reach every coordinate entry: own state, the targets and the
peer slots that hold a peer, and nothing else (empty slots and the mask stay as they are).

The documented semantics (``spin_envs.wrappers``): noise adds ``N(0, σ²)`` to each coordinate
entry, clipped into the observation space (coordinates within ``±2L``); dropout sets each
coordinate entry to 0 with probability ``rate``. Both the PettingZoo wrappers and the batched
vector env are checked against the unstressed observation of the same true state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import scipy.stats

import spin_envs

#: Six agents in a cluster (each sees the other five: slots 0–4 full, 5–7 empty) and four
#: isolated agents with no peer at all.
CLUSTER = [[30.0, 30.0], [36.0, 30.0], [42.0, 30.0], [30.0, 36.0], [36.0, 36.0], [42.0, 36.0]]
LONERS = [[80.0, 80.0], [80.0, 10.0], [10.0, 80.0], [60.0, 60.0]]
POSITIONS = np.array(CLUSTER + LONERS)
STEPS = 25  # zero actions: the state stays put, each step draws a fresh stress sample


def _entry_masks(env: Any) -> dict[str, np.ndarray]:
    """Boolean ``(N, D)`` masks of the entry kinds for :data:`POSITIONS`."""
    lay, k = env.layout, env.config.k_max
    n, d = len(POSITIONS), env.obs_dim
    kinds = {name: np.zeros((n, d), bool) for name in ("own", "targets", "full_peers", "empty_peers", "mask")}
    kinds["own"][:, :4] = True
    kinds["targets"][:, lay["targets"]] = True
    slots = np.zeros((n, k), bool)
    slots[:6, :5] = True
    peer_cols = np.arange(lay["peers"].start, lay["peers"].stop).reshape(k, 2)
    for i in range(n):
        kinds["full_peers"][i, peer_cols[slots[i]].ravel()] = True
        kinds["empty_peers"][i, peer_cols[~slots[i]].ravel()] = True
    kinds["mask"][:, lay["peer_mask"]] = True
    return kinds


def _single_run(stress: dict[str, float], seed: int = 3) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """``(clean (T, N, D), stressed (T, N, D), entry masks)`` through ``spin_envs.make`` wrappers."""
    cfg = {"n_agents": len(POSITIONS), "max_cycles": STEPS + 1}
    plain = spin_envs.make("coverage", **cfg)
    noisy = spin_envs.make("coverage", **cfg, **stress)
    options = {"positions": POSITIONS}
    clean = [np.stack(list(plain.reset(seed=seed, options=options)[0].values()))]
    seen = [np.stack(list(noisy.reset(seed=seed, options=options)[0].values()))]
    hold = {a: np.zeros(5, np.float32) for a in plain.possible_agents}
    for _ in range(STEPS):
        clean.append(np.stack(list(plain.step(hold)[0].values())))
        seen.append(np.stack(list(noisy.step(hold)[0].values())))
    clean_arr, seen_arr = np.stack(clean), np.stack(seen)
    # the state never moved: every clean observation is the first
    assert (clean_arr == clean_arr[0]).all()
    return clean_arr, seen_arr, _entry_masks(plain.unwrapped)


def _vector_run(stress: dict[str, float], seed: int = 3) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """The same through ``make_vec`` (two copies, both at :data:`POSITIONS`), copy 0's frames then copy 1's."""
    cfg = {"n_agents": len(POSITIONS), "max_cycles": STEPS + 1}
    e = 2
    plain = spin_envs.make_vec("coverage", num_envs=e, **cfg)
    noisy = spin_envs.make_vec("coverage", num_envs=e, **cfg, **stress)
    options = {"positions": np.stack([POSITIONS] * e)}
    clean = [plain.reset(seed=seed, options=options)[0]]
    seen = [noisy.reset(seed=seed, options=options)[0]]
    hold = np.zeros((e, len(POSITIONS), 5))
    for _ in range(STEPS):
        clean.append(plain.step(hold)[0])
        seen.append(noisy.step(hold)[0])
    n, d = len(POSITIONS), plain.world.obs_dim
    masks = _entry_masks(spin_envs.make("coverage", n_agents=n).unwrapped)

    def copy_major(frames: list[np.ndarray]) -> np.ndarray:  # (T, E, N, D) -> (E·T, N, D)
        return np.stack(frames).swapaxes(0, 1).reshape(-1, n, d)

    return copy_major(clean), copy_major(seen), masks


RUNS = {"single": _single_run, "vector": _vector_run}


@pytest.mark.parametrize("path", list(RUNS))
def test_noise_perturbs_every_coordinate_entry_and_only_those(path: str) -> None:
    """Own state, targets and full peer slots all move; empty slots and the mask never do."""
    sigma = 1.5
    clean, seen, kinds = RUNS[path]({"noise_sigma": sigma})
    diff = seen.astype(np.float64) - clean.astype(np.float64)
    for name in ("own", "targets", "full_peers"):
        values = diff[:, kinds[name]]
        assert (values != 0).all(), f"noise missed some {name} entries"
        assert abs(values.mean()) < 0.15, name
        assert abs(values.std() / sigma - 1.0) < 0.1, name
    np.testing.assert_array_equal(seen[:, kinds["empty_peers"]], 0.0)
    np.testing.assert_array_equal(seen[:, kinds["mask"]], clean[:, kinds["mask"]])


@pytest.mark.parametrize("path", list(RUNS))
def test_noise_is_independent_across_peer_slots_and_steps(path: str) -> None:
    """Each peer entry gets its own draw: no two slots or steps share a noise value."""
    clean, seen, kinds = RUNS[path]({"noise_sigma": 1.0})
    diff = (seen.astype(np.float64) - clean.astype(np.float64))[:, kinds["full_peers"]]
    assert len(np.unique(diff)) > 0.99 * diff.size


@pytest.mark.parametrize("path", list(RUNS))
def test_noise_on_peer_slots_and_targets_is_gaussian(path: str) -> None:
    """The standardised noise passes a Kolmogorov–Smirnov test against N(0, 1) (a shortcut in the
    Box–Muller draw keeps the standard deviation near 1 but not the shape)."""
    sigma = 0.5
    clean, seen, kinds = RUNS[path]({"noise_sigma": sigma})
    diff = (seen.astype(np.float64) - clean.astype(np.float64)) / sigma
    for name in ("targets", "full_peers"):
        sample = diff[:, kinds[name]].ravel()
        assert scipy.stats.kstest(sample, "norm").pvalue > 1e-3, name
        assert abs(scipy.stats.kurtosis(sample)) < 0.3, name


@pytest.mark.parametrize("path", list(RUNS))
def test_dropout_reaches_peer_slots_at_its_rate(path: str) -> None:
    """Dropout only ever zeroes entries; full peer slots and targets are dropped at about ``rate``."""
    rate = 0.3
    clean, seen, kinds = RUNS[path]({"dropout_rate": rate})
    changed = seen != clean
    np.testing.assert_array_equal(seen[changed], 0.0)
    for name in ("own", "targets", "full_peers"):
        present = clean[:, kinds[name]] != 0  # velocities and axis-aligned peer offsets are 0 already
        share = (seen[:, kinds[name]][present] == 0).mean()
        assert abs(share - rate) < 0.05, (name, share)
    assert not changed[:, kinds["empty_peers"] | kinds["mask"]].any()


@pytest.mark.parametrize("path", list(RUNS))
def test_dropout_at_rate_one_drops_every_coordinate_entry(path: str) -> None:
    """The range end ``rate = 1``: every coordinate entry is 0, the peer mask is untouched."""
    clean, seen, kinds = RUNS[path]({"dropout_rate": 1.0})
    coordinates = kinds["own"] | kinds["targets"] | kinds["full_peers"] | kinds["empty_peers"]
    np.testing.assert_array_equal(seen[:, coordinates], 0.0)
    np.testing.assert_array_equal(seen[:, kinds["mask"]], clean[:, kinds["mask"]])
    assert (clean[:, kinds["full_peers"]] != 0).any()  # there was something to drop


@pytest.mark.parametrize("path", list(RUNS))
def test_huge_noise_is_clipped_to_the_observation_space(path: str) -> None:
    """Noisy coordinates are clipped into ``[−2L, 2L]``: with σ far beyond L every entry sits on a bound."""
    clean, seen, kinds = RUNS[path]({"noise_sigma": 1e9})
    coordinates = kinds["own"] | kinds["targets"] | kinds["full_peers"]
    np.testing.assert_array_equal(np.abs(seen[:, coordinates]), 200.0)
    assert (seen[:, coordinates] > 0).any() and (seen[:, coordinates] < 0).any()
    np.testing.assert_array_equal(seen[:, kinds["empty_peers"]], 0.0)
    np.testing.assert_array_equal(seen[:, kinds["mask"]], clean[:, kinds["mask"]])


def test_noise_and_dropout_together_keep_empty_slots_empty() -> None:
    """Noise then dropout: a dropped entry is exactly 0, a kept one is noisy, empty slots stay 0."""
    clean, seen, kinds = _single_run({"noise_sigma": 1.0, "dropout_rate": 0.5})
    full = seen[:, kinds["full_peers"]]
    assert 0.4 < (full == 0).mean() < 0.6
    kept = full != 0
    assert (full[kept] != clean[:, kinds["full_peers"]][kept]).all()
    np.testing.assert_array_equal(seen[:, kinds["empty_peers"]], 0.0)


def test_the_wrapper_and_the_vector_env_draw_the_same_peer_noise() -> None:
    """Copy ``e`` seeded ``s`` shows what the wrapper shows after ``reset(seed=s + e)``, peer slots included."""
    _, single, _ = _single_run({"noise_sigma": 2.0}, seed=10)
    _, other, _ = _single_run({"noise_sigma": 2.0}, seed=11)
    _, vector, _ = _vector_run({"noise_sigma": 2.0}, seed=10)
    t = STEPS + 1
    np.testing.assert_array_equal(vector[:t], single)  # copy 0, seed 10
    np.testing.assert_array_equal(vector[t:], other)  # copy 1, seed 11
