"""Checkpoint guards from the refusing side, each with its exact message, and their boundaries.

The files are the shipped Tracking policy checkpoint with one field changed, written with
``torch.save`` (as a hand-edited or foreign file would be), so no training run is needed.
"""

from __future__ import annotations

import copy
import re
import warnings
from pathlib import Path
from typing import Any

import pytest
import torch

import spin_envs
from mappo_training.checkpoint import (
    CheckpointError,
    OutOfRangeWarning,
    check_compatible,
    load_checkpoint,
    validate_payload,
)
from mappo_training.policy import MappoPolicy, shipped_checkpoint


@pytest.fixture(scope="module")
def shipped() -> dict[str, Any]:
    return load_checkpoint(shipped_checkpoint("tracking"))


def _write(payload: dict[str, Any], path: Path, **changes: Any) -> Path:
    out = copy.deepcopy(payload)
    for key, value in changes.items():
        if "." in key:
            outer, inner = key.split(".")
            out[outer][inner] = value
        else:
            out[key] = value
    torch.save(out, path)
    return path


def _refused(path: Path, what: str) -> None:
    message = f"checkpoint {path} is invalid: {what}"
    with pytest.raises(CheckpointError, match=f"^{re.escape(message)}$"):
        load_checkpoint(path)


def test_an_obs_dim_that_differs_from_env_info_is_refused(shipped: dict[str, Any], tmp_path: Path) -> None:
    """The checkpoint's ``obs_dim`` must be its env_info's: 18 (a ``k_max = 4`` env) against 30."""
    path = _write(shipped, tmp_path / "a.pt", obs_dim=18)
    _refused(path, "env_info obs_dim=30 differs from the checkpoint's obs_dim=18")


def test_an_obs_dim_mismatch_never_reaches_the_network(shipped: dict[str, Any], tmp_path: Path) -> None:
    """Loaded for the env the top-level ``obs_dim`` names, the file is refused up front instead of
    building an actor for 30 inputs and failing on the first 18-wide observation."""
    path = _write(shipped, tmp_path / "b.pt", obs_dim=18)
    env = spin_envs.make("tracking", k_max=4)
    message = f"checkpoint {path} is invalid: env_info obs_dim=30 differs from the checkpoint's obs_dim=18"
    with pytest.raises(CheckpointError, match=f"^{re.escape(message)}$"):
        MappoPolicy.from_checkpoint(path, env)


def test_an_env_info_obs_dim_off_its_layout_is_refused(shipped: dict[str, Any], tmp_path: Path) -> None:
    """``obs_dim = 4 + 2·n_targets + 3·k_max``: 31 for one target and eight peer slots is refused."""
    path = _write(shipped, tmp_path / "c.pt", obs_dim=31, **{"env_info.obs_dim": 31})
    _refused(path, "env_info obs_dim=31 does not match n_targets and k_max")


@pytest.mark.parametrize(
    ("changes", "what"),
    [
        ({"n_agents": 11}, "env_info n_agents=10 differs from the checkpoint's n_agents=11"),
        ({"scenario": "coverage"}, "env_info scenario='tracking' differs from the checkpoint's scenario='coverage'"),
        ({"n_agents": 0}, "n_agents=0, expected an integer >= 1"),
        ({"obs_dim": 0}, "obs_dim=0, expected an integer >= 1"),
        ({"iteration": -1}, "iteration=-1, expected an integer >= 0"),
        ({"frames": 1.5}, "frames=1.5, expected an integer >= 0"),
        ({"eval": [1, 2]}, "eval is a list, expected a dict or None"),
        ({"validated_n": [0, 5]}, "validated_n=[0, 5], expected [low, high] with integers 1 <= low <= high"),
        ({"validated_n": [5, 4]}, "validated_n=[5, 4], expected [low, high] with integers 1 <= low <= high"),
        ({"validated_n": [5]}, "validated_n=[5], expected [low, high] with integers 1 <= low <= high"),
        ({"env_info.k_max": -1}, "env_info fields ['k_max'] are not valid sizes: {'k_max': -1}"),
        ({"env_info.n_targets": 0}, "env_info fields ['n_targets'] are not valid sizes: {'n_targets': 0}"),
        ({"env_info.arena_size": 0.0}, "env_info fields ['arena_size'] are not valid sizes: {'arena_size': 0.0}"),
        (
            {"env_info.sense_radius": float("inf")},
            "env_info fields ['sense_radius'] are not valid sizes: {'sense_radius': inf}",
        ),
        ({"env_info": [1]}, "env_info is a list, expected a dict"),
    ],
)
def test_each_inconsistent_field_is_refused_with_its_message(
    shipped: dict[str, Any], tmp_path: Path, changes: dict[str, Any], what: str
) -> None:
    _refused(_write(shipped, tmp_path / "x.pt", **changes), what)


def test_a_config_for_another_swarm_is_refused(shipped: dict[str, Any], tmp_path: Path) -> None:
    config = {**shipped["config"], "n_agents": 12}
    _refused(
        _write(shipped, tmp_path / "y.pt", config=config), "config is for tracking with N=12, not the checkpoint's"
    )


@pytest.mark.parametrize(
    "changes",
    [{"validated_n": [1, 1]}, {"validated_n": [10, 10]}, {"iteration": 0}, {"eval": None}, {"validated_n": None}],
)
def test_range_ends_are_accepted(shipped: dict[str, Any], tmp_path: Path, changes: dict[str, Any]) -> None:
    payload = load_checkpoint(_write(shipped, tmp_path / "ok.pt", **changes))
    for key, value in changes.items():
        assert payload[key] == value


def test_check_compatible_refuses_another_observation_size_exactly(shipped: dict[str, Any]) -> None:
    message = "policy X was trained on tracking with N=10 (obs_dim=30): observation size 18 does not match"
    with pytest.raises(CheckpointError, match=f"^{re.escape(message)}$"):
        check_compatible(shipped, "tracking", 10, 18, where="policy X")
    message = "policy X was trained on tracking with N=10 (obs_dim=30), not on scenario 'coverage'"
    with pytest.raises(CheckpointError, match=f"^{re.escape(message)}$"):
        check_compatible(shipped, "coverage", 10, 30, where="policy X")


@pytest.mark.parametrize(("n", "warns"), [(9, True), (10, False), (100, False), (101, True)])
def test_the_validated_range_is_inclusive_at_both_ends(shipped: dict[str, Any], n: int, warns: bool) -> None:
    """``validated_n = [10, 100]``: N = 10 and N = 100 run quietly, one step outside warns."""
    assert shipped["validated_n"] == [10, 100]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_compatible(shipped, "tracking", n, 30, where="policy X", arena_size=100.0)
    got = [w for w in caught if issubclass(w.category, OutOfRangeWarning)]
    assert bool(got) is warns
    if warns:
        assert str(got[0].message) == (
            f"policy X was trained on tracking with N=10 (obs_dim=30) and validated on N = 10 … 100, not on N={n}: "
            "it runs (its parameters do not depend on N), but its quality there is unmeasured"
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_compatible(shipped, "tracking", n, 30, where="policy X", allow_other_n=True, arena_size=50.0)
    assert not caught


def test_another_arena_warns_and_the_training_arena_does_not(shipped: dict[str, Any]) -> None:
    with pytest.warns(OutOfRangeWarning) as record:
        check_compatible(shipped, "tracking", 10, 30, where="policy X", arena_size=50.0)
    assert str(record[0].message) == (
        "policy X was trained in arena_size=100, not 50: it runs, but its quality there is unmeasured"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_compatible(shipped, "tracking", 10, 30, where="policy X", arena_size=100.0)
        check_compatible(shipped, "tracking", 10, 30, where="policy X", arena_size=None)


def test_validate_payload_names_what_it_was_given(shipped: dict[str, Any]) -> None:
    with pytest.raises(
        CheckpointError,
        match=re.escape(
            "thing is not a spin-bench MAPPO checkpoint (expected format 'spin-bench-mappo/2', found 'list')"
        ),
    ):
        validate_payload([], "thing")
    with pytest.raises(CheckpointError, match=re.escape("thing has kind 'optimizer': expected 'train' or 'policy'")):
        validate_payload({**shipped, "kind": "optimizer"}, "thing")
    old = {**shipped, "format": "spin-bench-mappo/1", "kind": "train"}
    with pytest.raises(CheckpointError, match=re.escape("thing is a spin-bench-mappo/1 training checkpoint")):
        validate_payload(old, "thing")
    assert validate_payload({**shipped, "format": "spin-bench-mappo/1"}, "thing")["kind"] == "policy"
