"""Checks on what users hand to a world: actions and ``reset`` options.

Every error names the copy (in a batched world), the agent, the value and what is allowed.
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from types import FrameType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from spin_envs import kernels
from spin_envs.config import WorldConfig

#: Reset option keys a world understands.
RESET_KEYS = ("positions", "velocities", "targets", "target_path")

#: Bodies closer than ``2r`` minus this are refused as a starting state.
OVERLAP_TOLERANCE = 1e-6


def _where(copy: int, agent: int, batched: bool) -> str:
    return f"copy {copy}, agent_{agent}" if batched else f"agent_{agent}"


def check_actions(actions: Any, n_envs: int, n_agents: int, strict: bool, batched: bool = True) -> NDArray[np.float64]:
    """Validate actions ``(E, N, 5)`` and return them as ``(E, N, 5)`` C-contiguous float64, clipped into ``[0, 1]``.

    Args:
        actions: Array-like of shape ``(E, N, 5)``.
        n_envs: ``E``.
        n_agents: ``N``.
        strict: Raise on finite values outside ``[0, 1]`` instead of clipping.
        batched: Name the copy in errors (False for a single env, whose shape is ``(N, 5)``).

    Raises:
        ValueError: on a wrong shape, a non-real or non-numeric dtype, NaN/inf, or (strict)
            values outside ``[0, 1]``, naming the copy and agent.
    """
    want = (n_envs, n_agents, 5) if batched else (n_agents, 5)
    try:
        raw = np.asarray(actions)
    except ValueError as err:  # ragged nested sequences
        raise ValueError(f"actions are ragged ({err}): expected an array of shape {want}") from None
    if raw.shape != want:
        raise ValueError(
            f"actions have shape {raw.shape}: expected {want}, one row [hold, left, right, down, up] per agent"
        )
    raw = raw.reshape(n_envs, n_agents, 5)
    if raw.dtype.kind == "c":
        bad = np.argwhere(np.imag(raw) != 0)
        e, i = (int(bad[0][0]), int(bad[0][1])) if len(bad) else (0, 0)
        raise ValueError(f"action of {_where(e, i, batched)} is complex: expected real values in [0, 1]")
    if raw.dtype.kind not in "biuf":
        raise ValueError(f"actions have dtype {raw.dtype}: expected real numbers in [0, 1]")
    a = np.ascontiguousarray(raw, dtype=np.float64)
    # One compiled pass finds the first bad row, so the common case costs one call.
    status, e, i = kernels.action_status(a)
    if status == 1:
        raise ValueError(f"action of {_where(e, i, batched)} contains NaN or inf: expected finite values in [0, 1]")
    if status == 2:
        if strict:
            raise ValueError(
                f"action of {_where(e, i, batched)} is {a[e, i].tolist()}: expected values in [0, 1] (strict_actions=True)"
            )
        a = np.clip(a, 0.0, 1.0)
    return a


def _points(name: str, value: Any, shape: tuple[int, ...], cfg: WorldConfig, inside: bool) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=np.float64)
    except (ValueError, TypeError) as err:
        raise ValueError(f"options[{name!r}] is not numeric ({err}): expected shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"options[{name!r}] has shape {arr.shape}: expected {shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"options[{name!r}] contains NaN or inf")
    if inside and ((arr < 0).any() or (arr > cfg.arena_size).any()):
        raise ValueError(f"options[{name!r}] has points outside the arena [0, {cfg.arena_size}]²")
    return arr


_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


def caller_stacklevel() -> int:
    """The ``stacklevel`` that makes a ``warnings.warn`` issued right after name the first caller outside spin_envs.

    Counted from the function that calls this one, however many frames of the package (views,
    wrappers) stand between it and the user's code.
    """
    level = 1
    frame: FrameType | None = sys._getframe(1)
    while frame is not None and frame.f_code.co_filename.startswith(_PACKAGE):
        frame, level = frame.f_back, level + 1
    return level


def known_reset_options(options: dict[str, Any] | None) -> dict[str, Any]:
    """``options`` without the keys a world does not know, which are ignored with a ``UserWarning``."""
    options = dict(options or {})
    unknown = sorted(map(str, set(options) - set(RESET_KEYS)))
    if unknown:
        warnings.warn(
            f"ignoring unknown reset option(s) {unknown}: expected one of {list(RESET_KEYS)}",
            UserWarning,
            stacklevel=caller_stacklevel(),
        )
    return {k: v for k, v in options.items() if k in RESET_KEYS}


def check_reset_options(
    options: dict[str, Any] | None, cfg: WorldConfig, n_targets: int, max_cycles: int
) -> dict[str, NDArray[np.float64]]:
    """Validate ``reset`` options and return the given parts as float64 arrays.

    Keys: ``positions`` ``(N, 2)`` inside the arena with no two bodies overlapping (centre
    distance at least ``2r − 1e−6``); ``velocities`` ``(N, 2)`` with speeds at most
    ``max_speed``; ``targets`` ``(M, 2)`` inside the arena (for Tracking, the target at
    ``t = 0``: the path keeps its sampled amplitudes and phase); ``target_path``
    ``(max_cycles + 1, M, 2)`` inside the arena, the targets at every step ``0 … T`` (a
    recorded episode; supersedes the scenario's own motion). Unknown keys are ignored with a
    ``UserWarning``: generic tools (PettingZoo's ``parallel_api_test``) pass arbitrary keys.

    Raises:
        ValueError: naming the option, on a wrong shape, NaN/inf, points outside the arena,
            overlapping bodies, speeds above the cap, or both ``targets`` and ``target_path``.
    """
    options = known_reset_options(options)
    n = cfg.n_agents
    out: dict[str, NDArray[np.float64]] = {}
    if "positions" in options:
        pos = _points("positions", options["positions"], (n, 2), cfg, inside=True)
        if n >= 2 and cfg.min_distance > 0:
            threshold = cfg.min_distance - OVERLAP_TOLERANCE
            # query_pairs includes its radius and measures in its own way: ask a hair wider, then
            # keep the pairs strictly closer than the threshold by the distance the message shows.
            close = cKDTree(pos).query_pairs(threshold * (1 + 1e-9), output_type="ndarray")
            gaps = np.hypot(*(pos[close[:, 0]] - pos[close[:, 1]]).T) if len(close) else np.empty(0)
            close = close[gaps < threshold] if len(close) else close
            if len(close):
                i, j = (int(v) for v in close[np.lexsort((close[:, 1], close[:, 0]))][0])
                d = math.dist(pos[i], pos[j])
                raise ValueError(
                    f"options['positions'] has overlapping bodies: agent_{i} and agent_{j} are {d:.9g} apart, "
                    f"expected at least 2·body_radius = {cfg.min_distance}"
                )
        out["positions"] = pos
    if "velocities" in options:
        vel = _points("velocities", options["velocities"], (n, 2), cfg, inside=False)
        speed = np.hypot(vel[:, 0], vel[:, 1])
        if (speed > cfg.max_speed * (1 + 1e-12)).any():
            i = int(np.argmax(speed))
            raise ValueError(
                f"options['velocities'] has agent_{i} at speed {speed[i]:.6g}: expected at most max_speed = {cfg.max_speed}"
            )
        out["velocities"] = vel
    if "targets" in options and "target_path" in options:
        raise ValueError("options has both 'targets' and 'target_path': give one (the path's first row is the start)")
    if "targets" in options:
        out["targets"] = _points("targets", options["targets"], (n_targets, 2), cfg, inside=True)
    if "target_path" in options:
        out["target_path"] = _points("target_path", options["target_path"], (max_cycles + 1, n_targets, 2), cfg, True)
    return out
