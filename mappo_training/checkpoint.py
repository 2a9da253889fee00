"""Checkpoints: atomic writes, validated reads, and clear refusals of mismatched files.

A training checkpoint is a ``torch.save`` dict::

    format         "spin-bench-mappo/1"
    kind           "train" (everything below) or "policy" (actor and metadata only)
    scenario, n_agents, obs_dim, env_info      what the actor was trained on
    config         TrainConfig.to_dict()
    actor          actor net state dict
    critic         critic net state dict            (train only)
    optimizer      Adam state dict                  (train only)
    iteration, frames, episode_counter              progress
    rng            {"torch": ByteTensor, "numpy": bit-generator state}   (train only)
    eval           last evaluation summary (or None)

Writes go to a temporary file in the same folder, are read back and checked, then
``os.replace``-d over the destination, so a crash or a bad write never leaves a
half-written checkpoint in place of the previous good one.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

FORMAT = "spin-bench-mappo/1"
REQUIRED = ("format", "kind", "scenario", "n_agents", "obs_dim", "env_info", "config", "actor")
TRAIN_REQUIRED = ("critic", "optimizer", "iteration", "frames", "episode_counter", "rng")


class CheckpointError(ValueError):
    """A checkpoint file is missing, corrupt, truncated, or for another env."""


def save_checkpoint(payload: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write ``payload`` atomically to ``path`` (tmp file, read-back check, ``os.replace``).

    Raises:
        CheckpointError: if the written bytes do not load back; ``path`` is then untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT, **payload}
    _check_fields(payload, str(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            torch.save(payload, fh)
            fh.flush()
            os.fsync(fh.fileno())
        load_checkpoint(tmp)  # never replace a good file by one that does not read back
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; a checkpoint is a data file to share
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate a checkpoint written by :func:`save_checkpoint`.

    Raises:
        CheckpointError: naming the file and what is wrong with it.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # torch raises RuntimeError, EOFError, UnpicklingError… on bad bytes
        raise CheckpointError(
            f"checkpoint {path} is corrupt or truncated ({type(err).__name__}: {err}); it was not loaded"
        ) from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a spin-bench MAPPO checkpoint (expected format {FORMAT!r})")
    _check_fields(payload, str(path))
    return payload


def _check_fields(payload: dict[str, Any], where: str) -> None:
    missing = [k for k in REQUIRED if k not in payload]
    if payload.get("kind") == "train":
        missing += [k for k in TRAIN_REQUIRED if k not in payload]
    elif payload.get("kind") != "policy":
        raise CheckpointError(f"checkpoint {where} has kind {payload.get('kind')!r}: expected 'train' or 'policy'")
    if missing:
        raise CheckpointError(f"checkpoint {where} is incomplete: missing {missing}")


def check_compatible(
    payload: dict[str, Any],
    scenario: str,
    n_agents: int,
    obs_dim: int,
    where: str = "checkpoint",
    allow_other_n: bool = False,
) -> None:
    """Refuse a checkpoint for another scenario, ``N`` or observation size.

    Raises:
        CheckpointError: naming what the checkpoint was trained on and what was asked for.
    """
    trained = f"{payload['scenario']} with N={payload['n_agents']} (obs_dim={payload['obs_dim']})"
    if payload["scenario"] != scenario:
        raise CheckpointError(f"{where} was trained on {trained}, not on scenario {scenario!r}")
    if payload["obs_dim"] != obs_dim:
        raise CheckpointError(f"{where} was trained on {trained}: observation size {obs_dim} does not match")
    if payload["n_agents"] != n_agents and not allow_other_n:
        raise CheckpointError(
            f"{where} was trained on {trained}, not on N={n_agents}; the actor shares parameters across agents, "
            "so pass allow_other_n=True to run it at another N anyway"
        )


def policy_payload(train_payload: dict[str, Any]) -> dict[str, Any]:
    """The small, actor-only checkpoint shipped in the package, from a training checkpoint."""
    keep = ("scenario", "n_agents", "obs_dim", "env_info", "config", "actor", "iteration", "frames", "eval")
    return {**{k: train_payload.get(k) for k in keep}, "kind": "policy"}
