"""Per-copy state of the batched world: fresh stress streams on an unseeded first reset, and each
copy's own recorded target path."""

from __future__ import annotations

import numpy as np
import pytest

import spin_envs

START = np.column_stack([np.linspace(10.0, 90.0, 10), np.full(10, 50.0)])


def _coordinate_columns(env_id: str) -> np.ndarray:
    lay = spin_envs.make(env_id).unwrapped.layout
    return np.r_[0 : lay["peers"].start]


@pytest.mark.parametrize("stress", [{"noise_sigma": 1.0}, {"dropout_rate": 0.5}], ids=["noise", "dropout"])
def test_two_unseeded_vector_envs_draw_different_stress(stress: dict[str, float]) -> None:
    """An unseeded first reset keys each copy's stress stream from fresh entropy: two vector envs
    started in the same true state see different observations, and so do two copies of one env."""
    e = 2
    options = {"positions": np.stack([START] * e), "targets": np.full((e, 3, 2), 50.0)}
    first = spin_envs.make_vec("multi_goal", num_envs=e, **stress)
    second = spin_envs.make_vec("multi_goal", num_envs=e, **stress)
    a, _ = first.reset(options=options)
    b, _ = second.reset(options=options)
    np.testing.assert_array_equal(first.world.positions, second.world.positions)  # same true state
    cols = _coordinate_columns("multi_goal")
    assert not np.array_equal(a[..., cols], b[..., cols])
    assert not np.array_equal(a[0][:, cols], a[1][:, cols])
    # and the streams go on differing after the reset
    hold = np.zeros((e, 10, 5))
    assert not np.array_equal(first.step(hold)[0][..., cols], second.step(hold)[0][..., cols])


def test_an_unseeded_vector_env_still_reproduces_after_a_seeded_reset() -> None:
    """Fresh keys only where no seed was given: a later seeded reset is reproducible again."""
    options = {"positions": np.stack([START] * 2), "targets": np.full((2, 3, 2), 50.0)}
    first = spin_envs.make_vec("multi_goal", num_envs=2, noise_sigma=1.0)
    second = spin_envs.make_vec("multi_goal", num_envs=2, noise_sigma=1.0)
    first.reset(options=options)
    second.reset(options=options)
    np.testing.assert_array_equal(first.reset(seed=4, options=options)[0], second.reset(seed=4, options=options)[0])


@pytest.mark.parametrize("stress", [{"noise_sigma": 1.0}, {"dropout_rate": 0.5}], ids=["noise", "dropout"])
def test_two_unseeded_single_envs_draw_different_stress(stress: dict[str, float]) -> None:
    options = {"positions": START, "targets": np.full((3, 2), 50.0)}
    a, _ = spin_envs.make("multi_goal", **stress).reset(options=options)
    b, _ = spin_envs.make("multi_goal", **stress).reset(options=options)
    cols = _coordinate_columns("multi_goal")
    assert any(not np.array_equal(a[k][cols], b[k][cols]) for k in a)


def _paths(e: int, steps: int, m: int) -> np.ndarray:
    """``(E, T + 1, M, 2)`` paths, a different one per copy, inside the arena."""
    base = 20.0 + np.arange((steps + 1) * m * 2, dtype=float).reshape(steps + 1, m, 2)
    return np.stack([base + 7.0 * c for c in range(e)])


@pytest.mark.parametrize("env_id", ["tracking", "multi_goal"])
def test_each_copy_replays_its_own_target_path(env_id: str) -> None:
    """``reset(options={"target_path": (E, T + 1, M, 2)})`` gives copy ``e`` path ``e`` from step 0 on:
    each copy is the single env reset with that path and seed ``s + e``."""
    e, steps = 3, 4
    vec = spin_envs.make_vec(env_id, num_envs=e, max_cycles=steps)
    m = vec.world.n_targets
    paths = _paths(e, steps, m)
    obs, _ = vec.reset(seed=7, options={"target_path": paths})
    singles = [spin_envs.make(env_id, max_cycles=steps).unwrapped for _ in range(e)]
    ref = [env.reset_arrays(seed=7 + c, options={"target_path": paths[c]}) for c, env in enumerate(singles)]
    rng = np.random.default_rng(0)
    for t in range(steps + 1):
        np.testing.assert_array_equal(vec.world.targets, paths[:, t])
        targets = vec.state()[:, 40 : 40 + 2 * m].reshape(e, m, 2)
        np.testing.assert_array_equal(targets, paths[:, t].astype(np.float32))
        for c in range(e):
            np.testing.assert_array_equal(obs[c], ref[c], err_msg=f"copy {c} at step {t}")
        if t == steps:
            break
        actions = rng.random((e, 10, 5))
        obs = vec.step(actions)[0]
        ref = [env.step_arrays(actions[c])[0] for c, env in enumerate(singles)]


def test_a_masked_reset_gives_the_chosen_copy_its_own_path() -> None:
    """Resetting copy 2 alone with a path: copy 2 starts on row 2 of the option, not on row 0."""
    e, steps = 3, 5
    vec = spin_envs.make_vec("tracking", num_envs=e, max_cycles=steps)
    paths = _paths(e, steps, 1)
    vec.reset(seed=1)
    mask = np.array([False, False, True])
    obs, _ = vec.reset(seed=[None, None, 9], options={"reset_mask": mask, "target_path": paths})
    np.testing.assert_array_equal(vec.world.targets[2], paths[2, 0])
    single = spin_envs.make("tracking", max_cycles=steps).unwrapped
    np.testing.assert_array_equal(obs[2], single.reset_arrays(seed=9, options={"target_path": paths[2]}))
    vec.step(np.full((e, 10, 5), 0.5))
    np.testing.assert_array_equal(vec.world.targets[2], paths[2, 1])
    # the copies reset without a path move as the scenario says
    assert not np.array_equal(vec.world.targets[0], paths[0, 1])


def test_a_later_reset_without_a_path_drops_it_for_that_copy_only() -> None:
    """Copy 0 reset again without the option follows the scenario's own motion (as the single env
    with that seed does); copy 1, not reset, keeps replaying its path."""
    e, steps = 2, 5
    vec = spin_envs.make_vec("tracking", num_envs=e, max_cycles=steps)
    paths = _paths(e, steps, 1)
    vec.reset(seed=1, options={"target_path": paths})
    vec.step(np.full((e, 10, 5), 0.5))
    obs, _ = vec.reset(seed=[5, None], options={"reset_mask": np.array([True, False])})
    single = spin_envs.make("tracking", max_cycles=steps).unwrapped
    np.testing.assert_array_equal(obs[0], single.reset_arrays(seed=5))
    actions = np.full((e, 10, 5), 0.5)
    obs = vec.step(actions)[0]
    np.testing.assert_array_equal(obs[0], single.step_arrays(actions[0])[0])
    np.testing.assert_array_equal(vec.world.targets[0], single.targets)
    np.testing.assert_array_equal(vec.world.targets[1], paths[1, 2])
