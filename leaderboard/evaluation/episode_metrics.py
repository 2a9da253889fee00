"""Metrics of an episode's behaviour and trace, rather than of one state (docs/leaderboard.md).

Pure functions of ground-truth arrays, re-exported by :mod:`leaderboard.evaluation.metrics`:

- ``distributions``: ``(N, K)`` behaviour distributions, ``K = 5`` in the order
  ``[N, S, E, W, pin]``; entropies in nats;
- ``trajectory``: ``(T + 1, N, 2)``, the state before each step plus the final state;
- ``trace``: ``(T + 1,)`` task metric before each step and at the end;
- ``distances``: ``(N,)`` final per-agent distances.

Bad arguments raise ``ValueError`` naming the parameter, its value and what is allowed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from leaderboard.sandbox.factories import PolicyError

__all__ = [
    "DISTRIBUTION_TOL",
    "action_as_distribution",
    "p90_and_mad",
    "path_length",
    "per_agent_policy_entropy",
    "policy_entropy",
    "step_entropy",
    "steps_to_fraction",
]


def _distribution_rows(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Rows clipped at 0 and normalised to sum 1; an all-zero row becomes uniform."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-1] < 1:
        raise ValueError(f"{name} must have shape (N, K) with K >= 1, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got NaN or inf")
    arr = np.clip(arr, 0.0, None)
    total = arr.sum(axis=-1, keepdims=True)
    uniform = np.full_like(arr, 1.0 / arr.shape[-1])
    return np.where(total > 0, arr / np.where(total > 0, total, 1.0), uniform)


def action_as_distribution(actions: ArrayLike) -> NDArray[np.float64]:
    """Reads actions as behaviour distributions, for policies that expose none (the paper's rule).

    Args:
        actions: ``(N, 5)`` actions; negative entries count as 0.

    Returns:
        ``(N, 5)`` rows summing to 1; an all-zero action becomes uniform.
    """
    return _distribution_rows("actions", actions)


def per_agent_policy_entropy(distributions: ArrayLike) -> NDArray[np.float64]:
    """Shannon entropy (nats) of each behaviour distribution, with ``0 · ln 0 = 0``.

    Args:
        distributions: ``(..., K)`` non-negative weights, normalised here per row.

    Returns:
        ``(...)`` entropies in ``[0, ln K]``.
    """
    p = _distribution_rows("distributions", distributions)
    log_p = np.log(p, out=np.zeros_like(p), where=p > 0)
    return -(p * log_p).sum(axis=-1) + 0.0  # + 0.0: no -0.0 for deterministic rows


def policy_entropy(distributions: ArrayLike) -> float:
    """Mean over agents of :func:`per_agent_policy_entropy`, ``(N, K)`` rows; nats."""
    return float(per_agent_policy_entropy(distributions).mean())


def path_length(trajectory: ArrayLike) -> float:
    """Mean over agents of the distance travelled, ``Σ_t ‖x_{t+1} − x_t‖``.

    Args:
        trajectory: ``(T + 1, N, 2)`` positions; ``T = 0`` gives 0.

    Returns:
        Mean path length in arena units.
    """
    traj = np.asarray(trajectory, dtype=np.float64)
    if traj.ndim != 3 or traj.shape[0] < 1 or traj.shape[1] < 1 or traj.shape[2] != 2:
        raise ValueError(f"trajectory must have shape (T + 1, N, 2), got shape {traj.shape}")
    if not np.all(np.isfinite(traj)):
        raise ValueError("trajectory must be finite, got NaN or inf")
    return float(np.linalg.norm(np.diff(traj, axis=0), axis=-1).sum(axis=0).mean())


def p90_and_mad(distances: ArrayLike) -> tuple[float, float]:
    """90th percentile and mean absolute deviation of a per-agent distance distribution.

    Args:
        distances: ``(N,)`` final per-agent distances, ``N >= 1``.

    Returns:
        ``(np.percentile(d, 90), mean |d − mean d|)``; the percentile interpolates linearly.
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 1 or d.size < 1:
        raise ValueError(f"distances must have shape (N,) with N >= 1, got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError("distances must be finite, got NaN or inf")
    return float(np.percentile(d, 90)), float(np.abs(d - d.mean()).mean())


def steps_to_fraction(trace: ArrayLike, fraction: float = 0.9, higher_is_better: bool = False) -> int:
    """First step at which the improvement reaches ``fraction`` of the final improvement.

    The improvement at step ``t`` is ``trace[0] − trace[t]`` (``trace[t] − trace[0]`` when
    higher is better). If the final improvement is not positive, nothing needs reaching and
    the result is 0.

    Args:
        trace: ``(T + 1,)`` task metric before each step and at the end.
        fraction: share of the final improvement, in ``(0, 1]``.
        higher_is_better: direction of the metric.

    Returns:
        Step index in ``[0, T]``.
    """
    values = np.asarray(trace, dtype=np.float64)
    if values.ndim != 1 or values.size < 1:
        raise ValueError(f"trace must have shape (T + 1,) with T >= 0, got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError("trace must be finite, got NaN or inf")
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction!r}")
    gain = values - values[0] if higher_is_better else values[0] - values
    if gain[-1] <= 0:
        return 0
    return int(np.argmax(gain >= fraction * gain[-1]))


#: How far from 1 a behaviour distribution's row may sum (float32 softmax rows are well inside).
DISTRIBUTION_TOL = 1e-5


def step_entropy(policy: Any, actions: NDArray[np.float64], who: str) -> float:
    """Mean over agents of the entropy of the behaviour distribution, else of the normalised action.

    Args:
        policy: The policy that produced ``actions``.
        actions: ``(N, 5)`` actions of the step.
        who: The policy's name, for error messages.

    A policy that offers ``behaviour_entropy()`` (``(N,)`` nats, e.g. CBBA's over thousands of
    slots) is asked that instead, so that no ``(N, K)`` distribution is built.

    Raises:
        PolicyError: if what the policy reports is no distribution (or no entropy) of its agents.
    """
    entropy = getattr(policy, "behaviour_entropy", None)
    values = entropy() if callable(entropy) else None
    if values is not None:
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (actions.shape[0],) or not np.all(np.isfinite(values)) or values.min() < 0:
            raise PolicyError(f"policy {who!r}: behaviour_entropy() must return N finite values >= 0")
        return float(values.mean())
    getter = getattr(policy, "behaviour_distribution", None)
    dist = getter() if callable(getter) else None
    if dist is None:
        return policy_entropy(action_as_distribution(actions))
    dist = np.asarray(dist, dtype=np.float64)
    if dist.ndim != 2 or dist.shape[0] != actions.shape[0] or dist.shape[1] < 1:
        raise PolicyError(f"policy {who!r}: behaviour_distribution() must return (N, K) rows, got shape {dist.shape}")
    if not np.all(np.isfinite(dist)) or dist.min() < 0:
        raise PolicyError(f"policy {who!r}: behaviour_distribution() must return finite values >= 0")
    worst = float(np.abs(dist.sum(axis=1) - 1.0).max())
    if worst > DISTRIBUTION_TOL:  # rescaled rows would hide a policy that reports what it does not do
        raise PolicyError(
            f"policy {who!r}: behaviour_distribution() rows must sum to 1 within {DISTRIBUTION_TOL:g}, "
            f"one is off by {worst:.3g}"
        )
    return policy_entropy(dist)
