"""Hostile and mangled checkpoints: nothing in a file runs, and every defect is a CheckpointError.

The files are written by the tests themselves. The "evil" one pickles an object whose
``__reduce__`` would create a marker file when unpickled, so a test can tell whether any
reader ran it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

import spin_envs
import spin_policies
from mappo_training.checkpoint import FORMAT, CheckpointError, load_checkpoint, policy_payload, save_checkpoint
from mappo_training.policy import MappoPolicy, shipped_checkpoint
from mappo_training.trainer import train

from .conftest import tiny_config

# The session's trained run is made once per worker: one worker runs the modules that read it.
pytestmark = pytest.mark.xdist_group("trained_run")


class _Evil:
    """Unpickling this creates ``marker``: the proof that a reader executed code from the file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (os.makedirs, (str(self.marker),))


@pytest.fixture(scope="module")
def good(trained_run: tuple[Path, dict]) -> dict[str, Any]:
    return load_checkpoint(trained_run[0] / "checkpoint.pt")


def _policy_file(good: dict[str, Any], path: Path, **changes: Any) -> Path:
    torch.save({**policy_payload(good), "format": FORMAT, **changes}, path)
    return path


def test_a_checkpoint_that_would_run_code_is_refused_by_every_reader(good: dict[str, Any], tmp_path: Path) -> None:
    marker = tmp_path / "code_ran"
    evil = _policy_file(good, tmp_path / "evil.pt", eval=_Evil(marker))
    env = spin_envs.make("tracking")
    readers = {
        "load_checkpoint": lambda: load_checkpoint(evil),
        "MappoPolicy.from_checkpoint": lambda: MappoPolicy.from_checkpoint(evil, env),
        "spin_policies.make": lambda: spin_policies.make("mappo", env, checkpoint=str(evil)),
    }
    for name, read in readers.items():
        with pytest.raises(CheckpointError, match=r"refused: it refers to the Python object .*makedirs"):
            read()
        assert not marker.exists(), f"{name} ran code from the file"
    run = tmp_path / "run"
    run.mkdir()
    torch.save({**good, "eval": _Evil(marker)}, run / "checkpoint.pt")
    with pytest.raises(CheckpointError, match="refused"):
        train(tiny_config("tracking"), run, resume=True, progress=False)
    assert not marker.exists()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"env_info": {"scenario": "tracking"}}, "env_info lacks"),
        ({"n_agents": "10"}, "n_agents='10'"),
        ({"scenario": "soccer"}, "scenario='soccer'"),
        ({"config": {"scenario": "tracking", "lr": -1.0}}, "config is not a valid TrainConfig"),
        ({"config": ["not", "a", "dict"]}, "config is a list"),
        ({"actor": "weights"}, "actor is a str"),
        ({"kind": "optimizer"}, "kind 'optimizer'"),
        ({"format": "spin-bench-mappo/99"}, "not a spin-bench MAPPO checkpoint"),
        ({"iteration": -3}, "iteration=-3"),
    ],
)
def test_mangled_fields_are_a_checkpoint_error(
    good: dict[str, Any], tmp_path: Path, changes: dict[str, Any], message: str
) -> None:
    path = _policy_file(good, tmp_path / "mangled.pt", **changes)
    with pytest.raises(CheckpointError, match=message):
        MappoPolicy.from_checkpoint(path)


def test_weights_that_do_not_fit_the_config_are_a_checkpoint_error(good: dict[str, Any], tmp_path: Path) -> None:
    actor = {k: v[..., :3].clone() if v.ndim else v for k, v in good["actor"].items()}
    path = _policy_file(good, tmp_path / "shapes.pt", actor=actor)
    with pytest.raises(CheckpointError, match="actor weights do not fit the network"):
        MappoPolicy.from_checkpoint(path)
    missing = dict(list(good["actor"].items())[1:])
    with pytest.raises(CheckpointError, match="actor weights do not fit"):
        MappoPolicy.from_checkpoint(_policy_file(good, tmp_path / "missing.pt", actor=missing))


@pytest.mark.parametrize("part", ["actor", "critic", "optimizer"])
def test_non_finite_weights_are_refused(good: dict[str, Any], tmp_path: Path, part: str) -> None:
    payload = {k: v for k, v in good.items()}
    if part == "optimizer":
        state = next(iter(good["optimizer"]["state"].values()))
        poisoned = {**state, "exp_avg": torch.full_like(state["exp_avg"], float("inf"))}
        payload["optimizer"] = {**good["optimizer"], "state": {0: poisoned}}
    else:
        name, weight = next((k, v) for k, v in good[part].items() if v.is_floating_point())
        payload[part] = {**good[part], name: torch.full_like(weight, float("nan"))}
    torch.save(payload, tmp_path / "nan.pt")
    with pytest.raises(CheckpointError, match="non-finite"):
        load_checkpoint(tmp_path / "nan.pt")
    with pytest.raises(CheckpointError, match="non-finite"):  # and it is never written either
        save_checkpoint(payload, tmp_path / "written.pt")
    assert not (tmp_path / "written.pt").exists()


def test_a_broken_rng_state_is_refused(good: dict[str, Any], tmp_path: Path) -> None:
    torch.save({**good, "rng": {"torch": torch.zeros(3), "numpy": {}, "python": ()}}, tmp_path / "rng.pt")
    with pytest.raises(CheckpointError, match="rng does not hold"):
        load_checkpoint(tmp_path / "rng.pt")


def test_a_training_checkpoint_holds_only_tensors_and_plain_values(good: dict[str, Any]) -> None:
    allowed = (torch.Tensor, str, int, float, bool, type(None))
    stack: list[Any] = [good]
    while stack:
        value = stack.pop()
        if isinstance(value, dict):
            stack.extend(value.values())
        elif isinstance(value, (list, tuple)):
            stack.extend(value)
        else:
            assert isinstance(value, allowed), type(value)
    assert good["format"] == FORMAT


# Actions of each shipped actor on one fixed observation batch, recorded with the loader that
# preceded the safe one (Tracking and Multi-Goal: when their any-N actors shipped): the shipped files
# load unchanged and act exactly as before.
SHIPPED_ACTIONS = {
    "tracking": ([0.6865785121917725, 0.7747013568878174, 0.4545908570289612, 0.01353311538696289, 0.854098379611969],
                 27.30683907866478),
    "coverage": ([0.5026410818099976, 0.6407746076583862, 0.40047672390937805, 0.4579073488712311, 0.4639112651348114],
                 24.60776874423027),
    "multi_goal": ([0.4952712655067444, 0.014997243881225586, 0.9803116321563721, 0.3809225261211395,
                    0.5866565704345703], 24.297995567321777),
}  # fmt: skip


@pytest.mark.parametrize("scenario", sorted(SHIPPED_ACTIONS))
def test_shipped_checkpoints_load_safely_and_act_as_before(scenario: str) -> None:
    path = shipped_checkpoint(scenario)
    torch.load(path, map_location="cpu", weights_only=True)  # plain data: no conversion was needed
    policy = MappoPolicy.from_checkpoint(path)
    obs = np.random.default_rng(0).uniform(0.0, 100.0, size=(10, policy.context.obs_dim)).astype(np.float32)
    actions = policy.act_array(obs)
    first, total = SHIPPED_ACTIONS[scenario]
    np.testing.assert_allclose(actions[0], first, rtol=0, atol=1e-6)
    assert float(actions.astype(np.float64).sum()) == pytest.approx(total, abs=1e-5)
