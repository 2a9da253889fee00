"""Robust aggregates with interval estimates, after Agarwal et al. (NeurIPS 2021).

Pure functions of score arrays, vectorised over bootstrap replicates, that compute what the
``rliable`` package computes (the test suite checks the point estimates against it to 1e-6)
in milliseconds rather than seconds:

- :func:`iqm`: the interquartile mean, ``scipy.stats.trim_mean(scores, 0.25)`` over every
  run of every task (rliable's ``aggregate_iqm``);
- :func:`iqm_interval`: the IQM with its percentile interval from a *stratified* bootstrap,
  which resamples the runs of each task independently (rliable's ``StratifiedBootstrap``);
- :func:`probability_of_improvement`: ``P(X > Y)`` per task (the Mann-Whitney U statistic
  over ``n_x · n_y``, ties counting one half), averaged over tasks, with its interval;
- :func:`score_distribution`: the performance profile, the fraction of runs better than
  each threshold ``τ``, with a pointwise interval.

Scores are laid out ``(runs, tasks)``; a 1-D array is one task. ``higher_is_better=False``
flips the comparisons (a distance improves downwards). The bootstrap draws from a
generator seeded with ``seed``, so the same scores always give the same interval.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import trim_mean

__all__ = [
    "BOOTSTRAP_REPS",
    "CONFIDENCE",
    "IQM_TRIM",
    "PROFILE_REPS",
    "Interval",
    "iqm",
    "iqm_interval",
    "iqm_range",
    "probability_of_improvement",
    "probability_of_improvement_tasks",
    "score_distribution",
    "score_distribution_tasks",
    "versus",
]

#: Share of runs cut from each end by the interquartile mean.
IQM_TRIM = 0.25
#: Bootstrap replicates behind an IQM or probability-of-improvement interval: the percentile
#: bounds then move by well under 1% of the interval's width from one generator seed to another.
BOOTSTRAP_REPS = 10_000
#: Replicates behind each point of a performance profile (rliable's default for profiles).
PROFILE_REPS = 2_000
#: Coverage of every interval.
CONFIDENCE = 0.95
# Bootstrap replicates are processed in chunks of about this many values, to bound memory.
_CHUNK_VALUES = 4_000_000


@dataclass(frozen=True)
class Interval:
    """A point estimate with its confidence interval.

    Attributes:
        point: The estimate on the scores themselves.
        low: Lower bound of the interval.
        high: Upper bound of the interval.
    """

    point: float
    low: float
    high: float


def _scores(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """``value`` as a finite ``(runs, tasks)`` float64 array with at least one run, or a ``ValueError``."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must have shape (runs,) or (runs, tasks) with runs, tasks >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got NaN or inf")
    return arr


def _check(reps: int, confidence: float) -> None:
    if isinstance(reps, bool) or not isinstance(reps, (int, np.integer)) or reps < 1:
        raise ValueError(f"reps={reps!r} is invalid: expected an integer >= 1")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence={confidence!r} is invalid: expected a number in (0, 1)")


def _bounds(replicates: NDArray[np.float64], confidence: float) -> tuple[NDArray, NDArray]:
    """Percentile bounds over the first axis (``method="percentile"`` of rliable/arch)."""
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(replicates, [tail, 100.0 - tail], axis=0)
    return low, high


def _resample(rng: np.random.Generator, scores: NDArray[np.float64], reps: int) -> NDArray[np.float64]:
    """``(reps, runs, tasks)`` stratified resamples: each task's runs drawn with replacement, independently."""
    runs, tasks = scores.shape
    idx = rng.integers(0, runs, size=(reps, runs, tasks))
    return np.take_along_axis(scores[None, :, :], idx, axis=1)


def _chunks(reps: int, values_per_rep: int) -> list[int]:
    size = max(1, _CHUNK_VALUES // max(values_per_rep, 1))
    return [min(size, reps - start) for start in range(0, reps, size)]


def iqm(scores: ArrayLike) -> float:
    """Interquartile mean over every run of every task.

    Args:
        scores: ``(runs,)`` or ``(runs, tasks)`` finite scores.

    Returns:
        The mean of the scores left after cutting ``floor(0.25 · runs · tasks)`` from each end
        (plain mean below 4 values).
    """
    return float(trim_mean(_scores("scores", scores), IQM_TRIM, axis=None))


def iqm_interval(
    scores: ArrayLike, *, reps: int = BOOTSTRAP_REPS, confidence: float = CONFIDENCE, seed: int = 0
) -> Interval:
    """The IQM and its stratified-bootstrap percentile interval.

    Args:
        scores: ``(runs,)`` or ``(runs, tasks)`` finite scores; an empty sequence gives NaNs.
        reps: Bootstrap replicates.
        confidence: Coverage of the interval.
        seed: Seeds the resampling.

    Returns:
        ``Interval(iqm, low, high)``; a single run gives ``low == high == point``.
    """
    _check(reps, confidence)
    if np.size(scores) == 0:
        return Interval(float("nan"), float("nan"), float("nan"))
    arr = _scores("scores", scores)
    rng = np.random.default_rng(seed)
    replicates = np.concatenate(
        [trim_mean(_resample(rng, arr, n).reshape(n, -1), IQM_TRIM, axis=1) for n in _chunks(reps, arr.size)]
    )
    low, high = _bounds(replicates, confidence)
    return Interval(iqm(arr), float(low), float(high))


def versus(est: Interval, other: Interval, higher_is_better: bool = True) -> str:
    """``"better"``/``"worse"`` where ``est``'s interval lies wholly beyond ``other``'s, else ``"≈"``.

    Disjoint intervals are the tables' criterion for a separated pair; the direction of the
    metric says which side is better.
    """
    if est.low > other.high:
        return "better" if higher_is_better else "worse"
    if est.high < other.low:
        return "worse" if higher_is_better else "better"
    return "≈"


def iqm_range(
    scores: ArrayLike, runs: int, *, reps: int = BOOTSTRAP_REPS, confidence: float = CONFIDENCE, seed: int = 0
) -> tuple[float, float]:
    """Where the IQM of ``runs`` runs falls, judged from a larger set of runs of the same task.

    A prediction interval rather than a confidence interval: the percentile range of the IQM
    of ``runs`` values drawn with replacement from ``scores``, so it is wider than
    :func:`iqm_interval` when ``runs`` is below the number of scores.

    Args:
        scores: ``(n,)`` finite scores of one task (an array of another shape is flattened).
        runs: Size of each draw.
        reps: Draws.
        confidence: Coverage of the range.
        seed: Seeds the draws.

    Returns:
        ``(low, high)``.
    """
    _check(reps, confidence)
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise ValueError(f"runs={runs!r} is invalid: expected an integer >= 1")
    values = _scores("scores", np.ravel(scores))[:, 0]
    rng = np.random.default_rng(seed)
    draws = np.concatenate(
        [trim_mean(values[rng.integers(0, values.size, size=(n, runs))], IQM_TRIM, axis=1) for n in _chunks(reps, runs)]
    )
    low, high = _bounds(draws, confidence)
    return float(low), float(high)


def _task_improvement(x: NDArray[np.intp], y: NDArray[np.intp], levels: int) -> NDArray[np.float64]:
    """``P(X > Y)`` of each replicate, from the runs' ranks among the task's distinct scores.

    Args:
        x: ``(B, n_x)`` codes of X's runs, ``0 <= code < levels`` in the order of the scores.
        y: ``(B, n_y)`` codes of Y's runs.
        levels: Number of distinct scores.

    Returns:
        ``(B,)`` Mann-Whitney ``U / (n_x · n_y)``: for each run of X, the runs of Y below it
        plus half those equal to it, from per-replicate histograms of Y (``O(B · (n + levels))``
        rather than every pair).
    """
    reps, ny = y.shape
    rows = np.arange(reps)[:, None] * levels
    hist = np.bincount((rows + y).ravel(), minlength=reps * levels).reshape(reps, levels)
    below = np.cumsum(hist, axis=1) - hist
    u = (np.take_along_axis(below, x, axis=1) + 0.5 * np.take_along_axis(hist, x, axis=1)).sum(axis=1)
    return u / (x.shape[1] * ny)


def _task_list(name: str, tasks: Sequence[ArrayLike]) -> list[NDArray[np.float64]]:
    """One finite ``(runs_t,)`` array per task, or a ``ValueError`` naming the bad one."""
    if len(tasks) < 1:
        raise ValueError(f"{name} must hold at least one task, got none")
    out = []
    for i, task in enumerate(tasks):
        if np.ndim(task) != 1:
            raise ValueError(f"{name}[{i}] must be a 1-D array of runs, got shape {np.shape(task)}")
        out.append(_scores(f"{name}[{i}]", task)[:, 0])
    return out


def probability_of_improvement(
    scores_x: ArrayLike,
    scores_y: ArrayLike,
    *,
    higher_is_better: bool = True,
    reps: int = BOOTSTRAP_REPS,
    confidence: float = CONFIDENCE,
    seed: int = 0,
) -> Interval:
    """Probability that a run of X beats a run of Y on the same task, averaged over tasks.

    Args:
        scores_x: ``(runs_x, tasks)`` scores of X (or ``(runs_x,)``, one task).
        scores_y: ``(runs_y, tasks)`` scores of Y on the same tasks, in the same order.
        higher_is_better: Direction of the scores; ``False`` means that X improves on Y
            when its score is lower.
        reps: Bootstrap replicates.
        confidence: Coverage of the interval.
        seed: Seeds the resampling.

    Returns:
        ``Interval(P(X > Y), low, high)``, all in ``[0, 1]``; see
        :func:`probability_of_improvement_tasks`.
    """
    x, y = _scores("scores_x", scores_x), _scores("scores_y", scores_y)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"scores_x and scores_y must have the same tasks, got shapes {x.shape} and {y.shape}")
    return probability_of_improvement_tasks(
        list(x.T), list(y.T), higher_is_better=higher_is_better, reps=reps, confidence=confidence, seed=seed
    )


def probability_of_improvement_tasks(
    tasks_x: Sequence[ArrayLike],
    tasks_y: Sequence[ArrayLike],
    *,
    higher_is_better: bool = True,
    reps: int = BOOTSTRAP_REPS,
    confidence: float = CONFIDENCE,
    seed: int = 0,
) -> Interval:
    """:func:`probability_of_improvement` with a run count of its own for every task.

    Per task, ``P(X > Y)`` is the Mann-Whitney ``U / (n_x · n_y)`` (a tie counts one half);
    the interval resamples the runs of X and of Y independently within each task.

    Args:
        tasks_x: One ``(runs_x_t,)`` array per task.
        tasks_y: One ``(runs_y_t,)`` array per task, the tasks in the same order.
        higher_is_better: Direction of the scores.
        reps: Bootstrap replicates.
        confidence: Coverage of the interval.
        seed: Seeds the resampling.

    Returns:
        ``Interval(P(X > Y), low, high)``.
    """
    _check(reps, confidence)
    xs, ys = _task_list("tasks_x", tasks_x), _task_list("tasks_y", tasks_y)
    if len(xs) != len(ys):
        raise ValueError(f"tasks_x and tasks_y must hold the same tasks, got {len(xs)} and {len(ys)}")
    sign = 1.0 if higher_is_better else -1.0
    rng = np.random.default_rng(seed)
    point = np.zeros(len(xs))
    per_task = np.zeros((reps, len(xs)))
    for t, (x, y) in enumerate(zip(xs, ys, strict=True)):
        # Codes of the distinct scores keep exact ties exact, whatever their magnitude.
        levels, codes = np.unique(np.concatenate([sign * x, sign * y]), return_inverse=True)
        cx, cy = codes[: x.size], codes[x.size :]
        point[t] = _task_improvement(cx[None, :], cy[None, :], levels.size)[0]
        start = 0
        for n in _chunks(reps, x.size + y.size + levels.size):
            xb = cx[rng.integers(0, x.size, size=(n, x.size))]
            yb = cy[rng.integers(0, y.size, size=(n, y.size))]
            per_task[start : start + n, t] = _task_improvement(xb, yb, levels.size)
            start += n
    low, high = _bounds(per_task.mean(axis=1), confidence)
    return Interval(float(point.mean()), float(low), float(high))


def score_distribution(
    scores: ArrayLike,
    taus: ArrayLike,
    *,
    higher_is_better: bool = True,
    reps: int = PROFILE_REPS,
    confidence: float = CONFIDENCE,
    seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Performance profile: the fraction of runs (over all tasks) better than each threshold.

    Args:
        scores: ``(runs,)`` or ``(runs, tasks)`` finite scores.
        taus: ``(K,)`` thresholds.
        higher_is_better: ``True``: a run counts when its score is ``> τ`` (rliable's
            definition); ``False``: when it is ``< τ``.
        reps: Bootstrap replicates (stratified over tasks).
        confidence: Coverage of the pointwise band.
        seed: Seeds the resampling.

    Returns:
        ``(fraction, low, high)``, each of shape ``(K,)``.
    """
    arr = _scores("scores", scores)
    return score_distribution_tasks(
        list(arr.T), taus, higher_is_better=higher_is_better, reps=reps, confidence=confidence, seed=seed
    )


def score_distribution_tasks(
    tasks: Sequence[ArrayLike],
    taus: ArrayLike,
    *,
    higher_is_better: bool = True,
    reps: int = PROFILE_REPS,
    confidence: float = CONFIDENCE,
    seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`score_distribution` with a run count of its own for every task.

    Every run of every task counts once in the fraction; the band resamples the runs of
    each task independently.

    Args:
        tasks: One ``(runs_t,)`` array per task.
        taus: ``(K,)`` thresholds.
        higher_is_better: Direction of the scores.
        reps: Bootstrap replicates.
        confidence: Coverage of the pointwise band.
        seed: Seeds the resampling.

    Returns:
        ``(fraction, low, high)``, each of shape ``(K,)``.
    """
    _check(reps, confidence)
    runs = _task_list("tasks", tasks)
    grid = np.asarray(taus, dtype=np.float64).ravel()
    total = sum(r.size for r in runs)

    def better(values: NDArray[np.float64]) -> NDArray[np.intp]:
        """``(B, n)`` runs of one task -> ``(B, K)`` counts of runs better than each τ."""
        flat = np.sort(values, axis=1)
        found = np.stack([np.searchsorted(row, grid, side="right" if higher_is_better else "left") for row in flat])
        return flat.shape[1] - found if higher_is_better else found

    rng = np.random.default_rng(seed)
    counts = np.zeros((reps, grid.size))
    for r in runs:
        start = 0
        for n in _chunks(reps, r.size + grid.size):
            counts[start : start + n] += better(r[rng.integers(0, r.size, size=(n, r.size))])
            start += n
    low, high = _bounds(counts / total, confidence)
    point = sum(better(r[None, :])[0] for r in runs) / total
    return np.asarray(point, dtype=np.float64), low, high
