"""``TrainConfig.device`` / ``--device``: where the learner runs, what is recorded, and checkpoints on any machine.

The runs are parametrized over :func:`~mappo_training.devices.available_devices`: on a machine
without a GPU they run once, on the CPU; with one, on the GPU too. A machine without a GPU is
simulated by patching ``torch.cuda.is_available``, and a file holding CUDA tensors by tagging its
storages ``cuda:0`` as ``torch.save`` writes them.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
import torch

import spin_envs
import spin_policies
from mappo_training.checkpoint import FORMAT, load_checkpoint, policy_payload, save_checkpoint
from mappo_training.cli import _parse_set, main
from mappo_training.config import TrainConfig
from mappo_training.devices import available_devices, resolve_device
from mappo_training.policy import MappoPolicy
from mappo_training.run_folder import RunFolderError, resumed_config
from mappo_training.trainer import Trainer, train

from .conftest import tiny_config

NO_GPU = "device='cuda' is invalid: expected 'cpu' or 'auto' on this machine, where torch finds no CUDA GPU " + (
    "(torch.cuda.is_available() is False)"
)


def _tensors(value: Any) -> list[torch.Tensor]:
    """Every tensor in a nested checkpoint payload."""
    if isinstance(value, torch.Tensor):
        return [value]
    if isinstance(value, dict):
        return [t for v in value.values() for t in _tensors(v)]
    if isinstance(value, (list, tuple)):
        return [t for v in value for t in _tensors(v)]
    return []


@pytest.fixture
def no_gpu(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


def test_auto_is_cuda_exactly_when_torch_sees_a_gpu(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert available_devices() == ("cpu", "cuda")
    assert resolve_device("auto") == torch.device("cuda")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert available_devices() == ("cpu",)
    assert resolve_device("auto") == resolve_device("cpu") == torch.device("cpu")


def test_cuda_without_a_gpu_is_refused_with_the_exact_message(no_gpu: None, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(NO_GPU)}$"):
        resolve_device("cuda")
    out = tmp_path / "run"
    with pytest.raises(ValueError, match=f"^{re.escape(NO_GPU)}$"):
        Trainer(tiny_config(device="cuda"), out)
    assert not out.exists()  # refused before the run folder is made


def test_the_cli_refuses_cuda_without_a_gpu_before_training(
    no_gpu: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for flags in (["--device", "cuda"], ["--set", "device='cuda'"]):
        out = tmp_path / flags[0].strip("-")
        assert main(["--scenario", "tracking", "--out", str(out), "--no-progress", *flags]) == 2
        assert capsys.readouterr().err.strip() == f"spin-mappo-train: {NO_GPU}"
        assert not out.exists()


def test_a_gpu_learner_with_ray_workers_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    message = "device='cuda' is invalid with backend='ray': expected 'cpu' (collection on Ray workers is built for a "
    with pytest.raises(ValueError, match=f"^{re.escape(message)}learner on the CPU\\)$"):
        resolve_device("auto", "ray")
    assert resolve_device("cpu", "ray") == torch.device("cpu")


@pytest.mark.parametrize(("given", "closest"), [("tpu", "cpu"), ("cdua", "cuda")])
def test_an_unknown_device_flag_lists_the_devices_and_the_closest(
    given: str, closest: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--scenario", "tracking", "--out", str(tmp_path), "--device", given])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"spin-mappo-train: error: argument --device: unknown device {given!r}: expected one of cpu, cuda, auto. "
        f"Did you mean {closest!r}?"
    )


def test_device_is_a_config_field_set_like_any_other() -> None:
    assert _parse_set(["device=cuda"]) == {"device": "cuda"}
    # Not checked against the machine here: a checkpoint of a GPU run must read anywhere.
    assert TrainConfig.for_scenario("tracking", device="cuda").device == "cuda"
    assert TrainConfig().device == "cpu"
    with pytest.raises(ValueError, match=re.escape("device='tpu' is invalid: expected one of ['cpu', 'cuda', 'auto']")):
        TrainConfig(device="tpu")


def test_the_help_lists_the_device_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "--device {cpu,cuda,auto} where the learner's networks and batches live: cpu, cuda, or auto" in help_text


def test_a_resume_may_move_the_learner_but_not_change_the_run(tmp_path: Path) -> None:
    saved = tiny_config(device="cuda")
    moved = resumed_config(saved, saved.replace(device="cpu"), tmp_path / "checkpoint.pt", 1)
    assert moved.device == "cpu" and moved.replace(device="cuda") == saved
    with pytest.raises(RunFolderError, match=r"cannot change lr=0\.5 \(the run has 0\.0015\)"):
        resumed_config(saved, saved.replace(device="cpu", lr=0.5), tmp_path / "checkpoint.pt", 1)


@pytest.mark.slow
@pytest.mark.parametrize("device", available_devices())
def test_a_run_learns_on_the_device_and_records_it(device: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    trainer = Trainer(tiny_config(iterations=2, device=device), out)
    trainer.run(progress=False, stop_after_iterations=1)
    assert {p.device.type for p in trainer.loss.parameters()} == {device}
    trainer.save()
    # Written with CPU tensors: even a plain torch.load without map_location gives CPU tensors.
    raw = torch.load(out / "checkpoint.pt", weights_only=True)
    assert raw["device"] == device and raw["config"]["device"] == device
    assert {t.device.type for t in _tensors(raw)} == {"cpu"}
    # A resume may ask for another device; "auto" on a machine without a GPU is the CPU.
    summary = train(tiny_config(iterations=2, device="auto"), out, resume=True, progress=False)
    expected = available_devices()[-1]
    assert summary["device"] == expected and summary["config"]["device"] == "auto"
    assert json.loads((out / "summary.json").read_text())["device"] == expected
    assert load_checkpoint(out / "checkpoint.pt")["device"] == expected
    policy = MappoPolicy.from_checkpoint(out / "checkpoint.pt", spin_envs.make("tracking"))
    assert {p.device.type for p in policy.net.parameters()} == {"cpu"}


def _cuda_tagged_save(payload: dict[str, Any], path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``torch.save`` as on a GPU: every storage is written with the location ``cuda:0``."""
    with monkeypatch.context() as patch:
        registry = [(-1, lambda s: "cuda:0" if s.device.type == "cpu" else None, lambda s, loc: None)]
        patch.setattr(torch.serialization, "_package_registry", registry + torch.serialization._package_registry)
        torch.save(payload, path)


@pytest.mark.xdist_group("trained_run")
def test_a_checkpoint_of_a_gpu_run_loads_on_the_cpu(
    trained_run: tuple[Path, dict], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    good = load_checkpoint(trained_run[0] / "checkpoint.pt")
    config = {**good["config"], "device": "cuda"}
    path = tmp_path / "gpu_policy.pt"
    _cuda_tagged_save({**policy_payload(good), "format": FORMAT, "device": "cuda", "config": config}, path, monkeypatch)
    if not torch.cuda.is_available():  # the file does hold CUDA storages: a plain read needs a GPU
        with pytest.raises(RuntimeError, match="Attempting to deserialize object on a CUDA device"):
            torch.load(path, weights_only=True)
    env = spin_envs.make("tracking")
    readers = {
        "load_checkpoint": lambda: load_checkpoint(path)["actor"],
        "MappoPolicy.from_checkpoint": lambda: MappoPolicy.from_checkpoint(path, env).net.state_dict(),
        "spin_policies.make": lambda: spin_policies.make("mappo", env, checkpoint=str(path)).net.state_dict(),
    }
    for name, read in readers.items():
        state = read()
        assert {t.device.type for t in _tensors(state)} == {"cpu"}, name
        for key, value in good["actor"].items():
            assert torch.equal(state[key], value), (name, key)
    # Exported again, the record of where it was trained stays.
    again = save_checkpoint(policy_payload(load_checkpoint(path)), tmp_path / "again.pt")
    assert load_checkpoint(again)["device"] == "cuda"


@pytest.mark.xdist_group("trained_run")
def test_a_recorded_device_must_name_one(trained_run: tuple[Path, dict], tmp_path: Path) -> None:
    from mappo_training.checkpoint import CheckpointError

    good = load_checkpoint(trained_run[0] / "checkpoint.pt")
    with pytest.raises(CheckpointError, match=r"device=3, expected the name of a torch device \('cpu', 'cuda'\)"):
        save_checkpoint({**policy_payload(good), "device": 3}, tmp_path / "bad.pt")
