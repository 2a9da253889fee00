"""``TrainConfig`` validation: each range end accepted, one step outside refused with the exact message."""

from __future__ import annotations

import math
import re
from typing import Any

import pytest

import spin_envs
from mappo_training.config import TrainConfig

BELOW_ONE = math.nextafter(1.0, 0.0)
ABOVE_ONE = math.nextafter(1.0, 2.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"scenario": "soccer"},
            # the registry as it is when the check runs: other tests register scenarios of their own
            "scenario='soccer' is invalid: expected one of {names}",
        ),
        ({"n_agents": 0}, "n_agents=0 is invalid: expected an integer >= 1"),
        ({"n_agents": True}, "n_agents=True is invalid: expected an integer >= 1"),
        ({"n_envs": 2.0}, "n_envs=2.0 is invalid: expected an integer >= 1"),
        ({"eval_every": 0}, "eval_every=0 is invalid: expected an integer >= 1"),
        ({"critic_pool_cells": 0}, "critic_pool_cells=0 is invalid: expected an integer >= 1"),
        ({"seed": -1}, "seed=-1 is invalid: expected an integer >= 0"),
        ({"snapshots": -1}, "snapshots=-1 is invalid: expected an integer >= 0"),
        (
            {"coverage_credit": "shapley"},
            "coverage_credit='shapley' is invalid: expected one of ['difference', 'centroid']",
        ),
        ({"device": "tpu"}, "device='tpu' is invalid: expected one of ['cpu', 'cuda', 'auto']"),
        ({"lr": 0.0}, "lr=0.0 is invalid: expected a number > 0"),
        ({"gamma": 0.0}, "gamma=0.0 is invalid: expected a number in (0, 1]"),
        ({"gamma": ABOVE_ONE}, f"gamma={ABOVE_ONE!r} is invalid: expected a number in (0, 1]"),
        ({"gae_lambda": -1e-12}, "gae_lambda=-1e-12 is invalid: expected a number in [0, 1]"),
        ({"gae_lambda": ABOVE_ONE}, f"gae_lambda={ABOVE_ONE!r} is invalid: expected a number in [0, 1]"),
        ({"clip_epsilon": 0.0}, "clip_epsilon=0.0 is invalid: expected a number > 0"),
        ({"entropy_coeff": -1e-12}, "entropy_coeff=-1e-12 is invalid: expected a number >= 0"),
        ({"max_grad_norm": 0.0}, "max_grad_norm=0.0 is invalid: expected a number > 0"),
        ({"reward_scale": 0.0}, "reward_scale=0.0 is invalid: expected a number > 0"),
        ({"initial_scale": 0.0}, "initial_scale=0.0 is invalid: expected a number > 0"),
        (
            {"n_envs": 2, "max_cycles": 10, "minibatch_frames": 21},
            "minibatch_frames=21 is invalid: expected at most frames_per_batch = n_envs * max_cycles = 20",
        ),
        ({"eval_seeds": ()}, f"eval_seeds=() is invalid: expected a non-empty tuple of integers in [0, {10**6})"),
        (
            {"eval_seeds": (10**6,)},
            f"eval_seeds=({10**6},) is invalid: expected a non-empty tuple of integers in [0, {10**6})",
        ),
        ({"eval_seeds": (-1,)}, f"eval_seeds=(-1,) is invalid: expected a non-empty tuple of integers in [0, {10**6})"),
    ],
)
def test_out_of_range_fields_are_refused_with_the_exact_message(changes: dict[str, Any], message: str) -> None:
    base = {"minibatch_frames": 10} if "n_envs" in changes else {}
    message = message.replace("{names}", str(spin_envs.scenario_names()))
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        TrainConfig(**{**base, **changes})


@pytest.mark.parametrize(
    "changes",
    [
        {"n_agents": 1},
        {"seed": 0},
        {"snapshots": 0},
        {"gamma": 1.0},
        {"gamma": 1e-12},
        {"gae_lambda": 0.0},
        {"gae_lambda": 1.0},
        {"gae_lambda": BELOW_ONE},
        {"entropy_coeff": 0.0},
        {"lr": 1e-300},
        {"n_envs": 2, "max_cycles": 10, "minibatch_frames": 20},
        {"eval_seeds": (0, 10**6 - 1)},
    ],
)
def test_range_ends_are_accepted(changes: dict[str, Any]) -> None:
    cfg = TrainConfig(**changes)
    for key, value in changes.items():
        assert getattr(cfg, key) == value


def test_from_dict_refuses_unknown_fields_with_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=re.escape("unknown TrainConfig field(s) ['gama']; valid fields: [")):
        TrainConfig.from_dict({"gama": 0.9})
    assert TrainConfig.from_dict(TrainConfig(gamma=1.0).to_dict()) == TrainConfig(gamma=1.0)


@pytest.mark.parametrize(("snapshots", "expected"), [(1, (4,)), (2, (2, 4)), (4, (1, 2, 3, 4)), (8, (1, 2, 3, 4))])
def test_snapshot_iterations_cover_the_budget_up_to_the_last_iteration(
    snapshots: int, expected: tuple[int, ...]
) -> None:
    cfg = TrainConfig(n_envs=2, max_cycles=10, minibatch_frames=20, total_frames=80, snapshots=snapshots)
    assert cfg.n_iterations == 4
    assert cfg.snapshot_iterations == expected


def test_iterations_round_up_to_whole_batches() -> None:
    """``total_frames`` one past a whole number of batches costs one more iteration."""
    base = {"n_envs": 2, "max_cycles": 10, "minibatch_frames": 20}
    assert TrainConfig(**base, total_frames=80).n_iterations == 4
    assert TrainConfig(**base, total_frames=81).n_iterations == 5
    assert TrainConfig(**base, total_frames=79).n_iterations == 4
    assert TrainConfig(**base, seed=2).train_seed_base == 3 * 10**6
