"""Where the learner runs: ``TrainConfig.device`` (``"cpu"``, ``"cuda"``, ``"auto"``) made a ``torch.device``.

The numba world steps on the CPU whatever the device; the collector moves its arrays to the
learner's device (:func:`mappo_training.distributed.make_collector`), and checkpoints are
written with CPU tensors and read with ``map_location="cpu"`` (:mod:`mappo_training.checkpoint`),
so a run trained on a GPU ships a policy that loads on any machine.
"""

from __future__ import annotations

import torch

from mappo_training.config import DEVICES
from spin_envs.config import alternatives

__all__ = ["available_devices", "check_backend_device", "resolve_device"]


def available_devices() -> tuple[str, ...]:
    """The concrete devices this machine can train on: ``("cpu",)``, plus ``"cuda"`` when torch sees a GPU."""
    return ("cpu", "cuda") if torch.cuda.is_available() else ("cpu",)


def resolve_device(requested: str, backend: str = "local") -> torch.device:
    """The ``torch.device`` of ``TrainConfig.device`` on this machine.

    Args:
        requested: ``"cpu"``, ``"cuda"`` or ``"auto"`` (``"cuda"`` when ``torch.cuda.is_available()``).
        backend: The collection backend (:data:`mappo_training.distributed.BACKENDS`); collection on
            Ray workers is built for a learner on the CPU, so ``"ray"`` takes ``"cpu"`` only.

    Raises:
        ValueError: naming ``device``, the value and what is allowed, for an unknown name, for
            ``"cuda"`` on a machine where torch finds no GPU, and for a GPU with ``backend="ray"``.
    """
    if requested not in DEVICES:
        raise ValueError(f"device={requested!r} is invalid: expected one of {list(DEVICES)}")
    if requested == "auto":
        requested = available_devices()[-1]
    if requested not in available_devices():
        raise ValueError(
            f"device={requested!r} is invalid: expected {alternatives([*available_devices(), 'auto'])} on this "
            "machine, where torch finds no CUDA GPU (torch.cuda.is_available() is False)"
        )
    device = torch.device(requested)
    check_backend_device(backend, device)
    return device


def check_backend_device(backend: str, device: torch.device) -> None:
    """Refuse a learner off the CPU with ``backend="ray"`` (collection on Ray workers is built for a CPU learner).

    Raises:
        ValueError: naming ``device``, the value and what is allowed.
    """
    if backend == "ray" and device.type != "cpu":
        raise ValueError(
            f"device={device.type!r} is invalid with backend='ray': expected 'cpu' (collection on Ray workers "
            "is built for a learner on the CPU)"
        )
