"""Checkpoints: safe and validated reads, atomic writes, clear refusals of mismatched files.

A checkpoint is a ``torch.save`` dict of tensors and plain Python values only (str, int,
float, bool, None, and lists, tuples and dicts of them), so that it is read with
``torch.load(..., weights_only=True)``: reading a file never runs code from it. Anything
else in a file, a file that does not parse, and a file whose fields are missing, of the
wrong type, inconsistent or non-finite is refused with :class:`CheckpointError`::

    format         "spin-bench-mappo/2"
    kind           "train" (everything below) or "policy" (actor and metadata only)
    scenario, n_agents, obs_dim, env_info      what the actor was trained on
    config         TrainConfig.to_dict() (its device is the one asked for: "cpu", "cuda" or "auto")
    device         optional: the device the learner ran on ("cpu", "cuda"); absent in older files
    actor          actor net state dict (finite tensors)
    critic         critic net state dict            (train only)
    optimizer      Adam state dict                  (train only)
    iteration, frames, episode_counter              progress
    rng            {"torch": ByteTensor, "numpy": {"bit_generator", "key" (624,) int64 tensor,
                   "pos", "has_gauss", "cached_gaussian"}, "python": random.getstate()}  (train only)
    eval           last evaluation summary (or None)
    validated_n    optional [low, high]: the swarm sizes the policy was scored on and is meant for
                   (absent: [n_agents, n_agents]); outside it a policy warns (OutOfRangeWarning)

Format 1 differs only in the training checkpoints, which kept the numpy RNG state as a
numpy object that a safe read refuses; its policy checkpoints (the shipped ones) are the
same data and are still read.

Tensors are written on the CPU and read with ``map_location="cpu"``, so a checkpoint of a run
on a GPU loads on a machine without one (and a file another tool saved with CUDA tensors does
too); the device it was trained on is only a record.

Writes go to a temporary file in the same folder, are read back and checked, then
``os.replace``-d over the destination, so a crash or a bad write never leaves a
half-written checkpoint in place of the previous good one.
"""

from __future__ import annotations

import math
import os
import pickle
import random
import re
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

import spin_envs
from mappo_training.config import TrainConfig

FORMAT = "spin-bench-mappo/2"
#: Formats this code reads, with the kinds each may hold.
READABLE_FORMATS: dict[str, tuple[str, ...]] = {"spin-bench-mappo/1": ("policy",), FORMAT: ("train", "policy")}
REQUIRED = ("format", "kind", "scenario", "n_agents", "obs_dim", "env_info", "config", "actor")
TRAIN_REQUIRED = ("critic", "optimizer", "iteration", "frames", "episode_counter", "rng")
ENV_INFO_INTS = ("n_agents", "n_targets", "k_max", "obs_dim")
ENV_INFO_FLOATS = ("arena_size", "max_speed", "sense_radius")
#: The MT19937 key length of numpy's legacy global generator.
_MT_KEY = 624


class CheckpointError(ValueError):
    """A checkpoint file is missing, unsafe, corrupt, truncated, inconsistent, or for another env."""


class OutOfRangeWarning(UserWarning):
    """A policy runs at a swarm size or in an arena it was not validated on (it runs, unvouched for)."""


def validated_range(payload: Mapping[str, Any]) -> tuple[int, int]:
    """``(low, high)``: the swarm sizes a checkpoint was validated on (its training ``N`` if it names none)."""
    rng = payload.get("validated_n")
    if rng is None:
        return int(payload["n_agents"]), int(payload["n_agents"])
    return int(rng[0]), int(rng[1])


# ----------------------------------------------------------------------------- RNG states


def capture_rng_state() -> dict[str, Any]:
    """The torch, numpy (legacy global) and Python RNG states, as tensors and plain values."""
    kind, key, pos, has_gauss, cached = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "bit_generator": str(kind),
            "key": torch.from_numpy(np.asarray(key, dtype=np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached),
        },
        "python": random.getstate(),
    }


def restore_rng_state(state: Mapping[str, Any]) -> None:
    """Set the three RNG states saved by :func:`capture_rng_state` (bit for bit)."""
    torch.set_rng_state(state["torch"])
    np_state = state["numpy"]
    key = np_state["key"].numpy().astype(np.uint32)
    np.random.set_state(
        (np_state["bit_generator"], key, np_state["pos"], np_state["has_gauss"], np_state["cached_gaussian"])
    )
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


# ----------------------------------------------------------------------------- validation


def _fail(where: str, what: str) -> CheckpointError:
    return CheckpointError(f"{where} is invalid: {what}")


def _is_int(value: Any, low: int = 0) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= low


def _is_positive_float(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


def _check_tensors(state: Any, where: str, name: str) -> None:
    """``state``: a mapping of names to tensors (nested mappings and lists allowed), all finite."""
    if not isinstance(state, Mapping):
        raise _fail(where, f"{name} is a {type(state).__name__}, expected a dict of tensors")
    stack: list[tuple[str, Any]] = [(f"{name}[{k!r}]", v) for k, v in state.items()]
    while stack:
        label, value = stack.pop()
        if isinstance(value, torch.Tensor):
            if value.is_floating_point() and not bool(torch.isfinite(value).all()):
                raise _fail(where, f"{label} holds non-finite values (NaN or inf)")
        elif isinstance(value, Mapping):
            stack.extend((f"{label}[{k!r}]", v) for k, v in value.items())
        elif isinstance(value, (list, tuple)):
            stack.extend((f"{label}[{i}]", v) for i, v in enumerate(value))
        elif isinstance(value, float) and not math.isfinite(value):
            raise _fail(where, f"{label} is {value!r}, expected a finite number")


def _check_env_info(payload: Mapping[str, Any], where: str) -> None:
    info = payload["env_info"]
    if not isinstance(info, Mapping):
        raise _fail(where, f"env_info is a {type(info).__name__}, expected a dict")
    missing = [k for k in ("scenario", *ENV_INFO_INTS, *ENV_INFO_FLOATS) if k not in info]
    if missing:
        raise _fail(where, f"env_info lacks {missing}")
    bad = [k for k in ENV_INFO_INTS if not _is_int(info[k], 1 if k != "k_max" else 0)]
    bad += [k for k in ENV_INFO_FLOATS if not _is_positive_float(info[k])]
    if bad:
        raise _fail(where, f"env_info fields {bad} are not valid sizes: { ({k: info[k] for k in bad}) }")
    if info["obs_dim"] != 4 + 2 * info["n_targets"] + 3 * info["k_max"]:
        raise _fail(where, f"env_info obs_dim={info['obs_dim']} does not match n_targets and k_max")
    for key in ("scenario", "n_agents", "obs_dim"):
        if info[key] != payload[key]:
            raise _fail(where, f"env_info {key}={info[key]!r} differs from the checkpoint's {key}={payload[key]!r}")


def _check_rng(rng: Any, where: str) -> None:
    try:
        np_state, version_state = rng["numpy"], rng["python"]
        ok = (
            isinstance(rng["torch"], torch.Tensor)
            and rng["torch"].dtype == torch.uint8
            and np_state["bit_generator"] == "MT19937"
            and isinstance(np_state["key"], torch.Tensor)
            and tuple(np_state["key"].shape) == (_MT_KEY,)
            and bool(((np_state["key"] >= 0) & (np_state["key"] < 2**32)).all())
            and _is_int(np_state["pos"])
            and _is_int(np_state["has_gauss"])
            and isinstance(np_state["cached_gaussian"], float)
            and len(version_state) == 3
            and all(_is_int(v) for v in version_state[1])
        )
    except (KeyError, TypeError, AttributeError, RuntimeError):
        ok = False
    if not ok:
        raise _fail(where, "rng does not hold the torch, numpy and Python RNG states of a training run")


def validate_payload(payload: Any, where: str) -> dict[str, Any]:
    """Check a checkpoint's structure, types, consistency and finiteness.

    Args:
        payload: What a checkpoint file holds (or is about to hold).
        where: What it is, for messages (``"checkpoint PATH"``).

    Returns:
        ``payload``, unchanged.

    Raises:
        CheckpointError: naming the file and the first problem found.
    """
    if not isinstance(payload, dict) or payload.get("format") not in READABLE_FORMATS:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(
            f"{where} is not a spin-bench MAPPO checkpoint (expected format {FORMAT!r}, found {found!r})"
        )
    kind = payload.get("kind")
    if kind not in ("train", "policy"):
        raise CheckpointError(f"{where} has kind {kind!r}: expected 'train' or 'policy'")
    if kind not in READABLE_FORMATS[payload["format"]]:
        raise CheckpointError(
            f"{where} is a {payload['format']} training checkpoint, whose RNG state cannot be read "
            "safely; resume is not possible (export its policy with that version, or start a new run)"
        )
    missing = [k for k in (*REQUIRED, *(TRAIN_REQUIRED if kind == "train" else ())) if k not in payload]
    if missing:
        raise CheckpointError(f"{where} is incomplete: missing {missing}")
    if payload["scenario"] not in spin_envs.scenario_names():
        raise _fail(where, f"scenario={payload['scenario']!r}, expected one of {spin_envs.scenario_names()}")
    for key in ("n_agents", "obs_dim"):
        if not _is_int(payload[key], 1):
            raise _fail(where, f"{key}={payload[key]!r}, expected an integer >= 1")
    _check_env_info(payload, where)
    if not isinstance(payload["config"], Mapping):
        raise _fail(where, f"config is a {type(payload['config']).__name__}, expected a dict")
    try:
        config = TrainConfig.from_dict(dict(payload["config"]))
    except (TypeError, ValueError) as err:
        raise _fail(where, f"config is not a valid TrainConfig ({err})") from None
    if (config.scenario, config.n_agents) != (payload["scenario"], payload["n_agents"]):
        raise _fail(where, f"config is for {config.scenario} with N={config.n_agents}, not the checkpoint's")
    _check_tensors(payload["actor"], where, "actor")
    for key in ("iteration", "frames", "episode_counter"):
        if key in payload and payload[key] is not None and not _is_int(payload[key]):
            raise _fail(where, f"{key}={payload[key]!r}, expected an integer >= 0")
    if kind == "train":
        _check_tensors(payload["critic"], where, "critic")
        optimizer = payload["optimizer"]
        if not isinstance(optimizer, Mapping) or not {"state", "param_groups"} <= set(optimizer):
            raise _fail(where, "optimizer is not an optimiser state dict (state, param_groups)")
        _check_tensors(optimizer, where, "optimizer")
        _check_rng(payload["rng"], where)
    rng = payload.get("validated_n")
    if rng is not None and not (
        isinstance(rng, (list, tuple)) and len(rng) == 2 and _is_int(rng[0], 1) and _is_int(rng[1], rng[0])
    ):
        raise _fail(where, f"validated_n={rng!r}, expected [low, high] with integers 1 <= low <= high")
    if "device" in payload and not (isinstance(payload["device"], str) and payload["device"]):
        raise _fail(where, f"device={payload['device']!r}, expected the name of a torch device ('cpu', 'cuda')")
    if payload.get("eval") is not None and not isinstance(payload["eval"], Mapping):
        raise _fail(where, f"eval is a {type(payload['eval']).__name__}, expected a dict or None")
    return payload


def load_module_state(module: Any, state: Mapping[str, Any], where: str, name: str) -> None:
    """``module.load_state_dict(state)`` (a module or an optimiser), a mismatch as a :class:`CheckpointError`."""
    try:
        module.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError, ValueError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(
            f"{where}: its {name} weights do not fit the network its config describes ({first})"
        ) from None


# ----------------------------------------------------------------------------- files


def _plain(value: Any) -> Any:
    """Numpy scalars as Python numbers and tensors on the CPU, recursively; plain values unchanged."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, torch.Tensor):
        return value.cpu()  # the same tensor when it is on the CPU already
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    return value


def save_checkpoint(payload: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write ``payload`` atomically to ``path`` (tmp file, read-back check, ``os.replace``).

    Raises:
        CheckpointError: if the payload is invalid or the written bytes do not load back;
            ``path`` is then untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = validate_payload(_plain({**payload, "format": FORMAT}), f"checkpoint {path}")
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


def _refused_global(err: Exception) -> str | None:
    """The Python global (a class or function) a weights-only read refused, if that is why it failed."""
    match = re.search(r"GLOBAL ([\w.]+)", str(err))
    return match.group(1) if match and "Weights only load failed" in str(err) else None


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate a checkpoint written by :func:`save_checkpoint`, without unpickling code.

    Raises:
        CheckpointError: naming the file and what is wrong with it.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises RuntimeError, EOFError, UnpicklingError… on bad bytes
        refused = _refused_global(err) if isinstance(err, pickle.UnpicklingError) else None
        if refused is not None:
            raise CheckpointError(
                f"checkpoint {path} was refused: it refers to the Python object {refused}, and a checkpoint holds "
                "only tensors and plain values (reading such an object could run code from the file); it was not loaded"
            ) from None
        raise CheckpointError(
            f"checkpoint {path} is corrupt or truncated ({type(err).__name__}: {str(err).strip()[:300]}); "
            "it was not loaded"
        ) from None
    return validate_payload(payload, f"checkpoint {path}")


def check_compatible(
    payload: dict[str, Any],
    scenario: str,
    n_agents: int,
    obs_dim: int,
    where: str = "checkpoint",
    allow_other_n: bool = False,
    arena_size: float | None = None,
) -> None:
    """Refuse a checkpoint for another scenario or observation size; warn outside its validated ``N`` or arena.

    The actor shares its parameters across agents and the critic pools over them, so a policy
    runs at any ``N``; outside :func:`validated_range` (or in another arena than its training
    one) nobody has measured how well, which an :class:`OutOfRangeWarning` says.

    Args:
        payload: A validated checkpoint.
        scenario: The scenario of the env the policy is about to act in.
        n_agents: That env's number of agents.
        obs_dim: That env's observation size per agent.
        where: What the checkpoint is, for messages.
        allow_other_n: The caller knowingly runs it outside its validated range: no warning.
        arena_size: The env's arena side; ``None`` skips the arena check.

    Raises:
        CheckpointError: naming what the checkpoint was trained on and what was asked for.
    """
    trained = f"{payload['scenario']} with N={payload['n_agents']} (obs_dim={payload['obs_dim']})"
    if payload["scenario"] != scenario:
        raise CheckpointError(f"{where} was trained on {trained}, not on scenario {scenario!r}")
    if payload["obs_dim"] != obs_dim:
        raise CheckpointError(f"{where} was trained on {trained}: observation size {obs_dim} does not match")
    if allow_other_n:
        return
    low, high = validated_range(payload)
    if not low <= n_agents <= high:
        warnings.warn(
            f"{where} was trained on {trained} and validated on N = {low} … {high}, not on N={n_agents}: "
            "it runs (its parameters do not depend on N), but its quality there is unmeasured",
            OutOfRangeWarning,
            stacklevel=3,
        )
    trained_arena = float(payload["env_info"]["arena_size"])
    if arena_size is not None and float(arena_size) != trained_arena:
        warnings.warn(
            f"{where} was trained in arena_size={trained_arena:g}, not {float(arena_size):g}: it runs, "
            "but its quality there is unmeasured",
            OutOfRangeWarning,
            stacklevel=3,
        )


def policy_payload(train_payload: dict[str, Any], validated_n: tuple[int, int] | None = None) -> dict[str, Any]:
    """The small, actor-only checkpoint shipped in the package, from a training (or policy) checkpoint.

    Args:
        train_payload: The checkpoint to take the actor from.
        validated_n: ``(low, high)``, the swarm sizes the policy was scored on; ``None`` keeps none
            (then only its training ``N`` counts as validated).
    """
    keep = ("scenario", "n_agents", "obs_dim", "env_info", "config", "actor", "iteration", "frames", "eval")
    out = {**{k: train_payload.get(k) for k in keep}, "kind": "policy"}
    if "device" in train_payload:
        out["device"] = train_payload["device"]
    if validated_n is not None:
        out["validated_n"] = [int(validated_n[0]), int(validated_n[1])]
    return out
