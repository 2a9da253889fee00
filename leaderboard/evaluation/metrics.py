"""Metrics of the benchmark (docs/leaderboard.md), as pure functions of ground-truth arrays.

Every function reads the true state (never an observation), so that the stress wrappers
cannot change how a controller is scored. Shapes follow the project's stacked-array layout:

- ``positions``: ``(N, 2)`` float64, agent centres in arena units;
- ``targets`` / ``goals``: ``(M, 2)`` float64 (one Tracking target, three MultiGoal goals,
  nine Coverage anchors);
- ``trajectory``: ``(T + 1, N, 2)``, the state before each step plus the final state;
- ``distributions``: ``(N, K)`` behaviour distributions, ``K = 5`` in the order
  ``[N, S, E, W, pin]``.

The arena is ``[0, arena_size]²`` (default side 100); ``lattice`` counts points per axis of
``linspace(0, arena_size, lattice)``. These common arguments are not repeated under each
function's ``Args``. Nearest-agent queries over lattices use a ``scipy.spatial.cKDTree``; a
point equidistant from several agents goes to the lowest agent index (as a dense ``argmin``
would), so that results do not depend on the tree's internals. Bad arguments raise
``ValueError`` naming the parameter, its value and what is allowed.

The measures of behaviour and of a trace (policy entropy, path length, P90/MAD,
steps to 90 %) live in :mod:`leaderboard.evaluation.episode_metrics` and are re-exported here.

``scenario`` is a registered short name or id (:data:`SCENARIOS` lists the names). The
scenario-dependent functions (:func:`task_metric`, :func:`task_distances`,
:func:`higher_is_better`, :func:`improvement`) validate their arguments and ask the scenario
object (:mod:`leaderboard.evaluation.scenarios`): its ``task_metric`` on a batch of one is the only
implementation of the metric, and :func:`spatial_entropy` is Coverage's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

import spin_envs
from leaderboard.evaluation.episode_metrics import action_as_distribution as action_as_distribution
from leaderboard.evaluation.episode_metrics import p90_and_mad as p90_and_mad
from leaderboard.evaluation.episode_metrics import path_length as path_length
from leaderboard.evaluation.episode_metrics import per_agent_policy_entropy as per_agent_policy_entropy
from leaderboard.evaluation.episode_metrics import policy_entropy as policy_entropy
from leaderboard.evaluation.episode_metrics import steps_to_fraction as steps_to_fraction
from leaderboard.evaluation.scenarios import resolve
from spin_envs import lloyd
from spin_envs.config import WorldConfig
from spin_envs.scenarios import base as scenario_base
from spin_envs.scenarios.coverage import spatial_entropy as _coverage_entropy

#: A registered scenario short name or id (``spin_envs.scenario_names()``, ``spin_envs.REGISTRY``).
Scenario = str

# Ties are broken among this many nearest agents: enough for, say, four agents on the corners
# of a square centred on a lattice point; wider exact ties need contrived layouts.
_TIE_CANDIDATES = 4


def _points(name: str, value: ArrayLike, *, min_rows: int = 1) -> NDArray[np.float64]:
    """Returns ``value`` as a finite ``(K, 2)`` float64 array, or raises naming ``name``."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < min_rows:
        raise ValueError(f"{name} must be an array of shape (K, 2) with K >= {min_rows}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got NaN or inf")
    return arr


def _positive(name: str, value: float) -> float:
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _count(name: str, value: int, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def __getattr__(name: str) -> Any:
    # SCENARIOS follows the registry, so that a scenario registered later is listed too.
    if name == "SCENARIOS":
        return tuple(spin_envs.scenario_names())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _metric_config(scenario: scenario_base.Scenario, n_agents: int, arena_size: float) -> WorldConfig:
    """The scenario's default config at this size, for scoring a given state.

    The start-sampling constraints (body radius, start margin) are relaxed: they limit how an
    env may be reset, not which states can be scored.
    """
    return scenario.config_cls(
        n_agents=n_agents, arena_size=_positive("arena_size", arena_size), body_radius=0.0, start_margin=0.0
    )


def arena_lattice(arena_size: float, lattice: int) -> NDArray[np.float64]:
    """Points of a ``lattice × lattice`` grid over the arena, boundaries included.

    Args:
        arena_size: side ``L`` of the arena ``[0, L]²``.
        lattice: points per axis (``linspace(0, L, lattice)``).

    Returns:
        ``(lattice², 2)`` array, x-major (point ``i·lattice + j`` is ``(x_i, y_j)``).
    """
    return scenario_base.arena_lattice(_positive("arena_size", arena_size), _count("lattice", lattice, 2))


def nearest_agent(points: ArrayLike, positions: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Distance to, and index of, the nearest agent for each query point.

    Args:
        points: ``(P, 2)`` query points.
        positions: ``(N, 2)`` agent positions, ``N >= 1``.

    Returns:
        ``(P,)`` distances and ``(P,)`` agent indices; ties go to the lowest agent index.
    """
    pts = _points("points", points)
    pos = _points("positions", positions)
    k = min(pos.shape[0], _TIE_CANDIDATES)
    dist_q, idx_q = cKDTree(pos).query(pts, k=k)
    # A query of (P, 2) points always returns arrays; the scalar case is for a single point.
    dist, idx = np.asarray(dist_q, dtype=np.float64), np.asarray(idx_q, dtype=np.intp)
    if k == 1:
        return dist, idx
    tied = dist <= dist[:, :1]
    chosen = np.where(tied, idx, pos.shape[0]).min(axis=1)
    return dist[:, 0], chosen.astype(np.intp)


def _nearest_distances(positions: NDArray[np.float64], targets: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(N,)`` distance of each agent to its nearest target (the scenarios' geometry)."""
    return scenario_base.nearest_distances(positions[None], targets[None])[0]


def mean_target_distance(positions: ArrayLike, target: ArrayLike) -> float:
    """Mean distance of the agents to the Tracking target.

    Args:
        target: ``(2,)`` or ``(1, 2)`` target position.

    Returns:
        ``mean_i ‖x_i − target‖``.
    """
    pos = _points("positions", positions)
    tgt = np.asarray(target, dtype=np.float64)
    if tgt.shape not in ((2,), (1, 2)):
        raise ValueError(f"target must have shape (2,) or (1, 2), got shape {tgt.shape}")
    return float(_nearest_distances(pos, _points("target", tgt.reshape(1, 2))).mean())


def per_agent_nearest_goal_distance(positions: ArrayLike, goals: ArrayLike) -> NDArray[np.float64]:
    """Distance of each agent to its nearest goal.

    Args:
        goals: ``(M, 2)`` goal positions, ``M >= 1``.

    Returns:
        ``(N,)`` array ``min_g ‖x_i − g‖``.
    """
    return _nearest_distances(_points("positions", positions), _points("goals", goals))


def mean_nearest_goal_distance(positions: ArrayLike, goals: ArrayLike) -> float:
    """MultiGoal task metric ``mean_i min_g ‖x_i − g‖``, ``goals`` of shape ``(M, 2)``."""
    return float(per_agent_nearest_goal_distance(positions, goals).mean())


def spatial_entropy(positions: ArrayLike, arena_size: float = 100.0, bins: int = 10) -> float:
    """Normalised Shannon entropy of the agents' occupancy histogram (Coverage task metric).

    The arena is cut into ``bins × bins`` equal cells; agent ``i`` lies in cell
    ``floor(x_i · bins / L)`` per axis, clipped to ``[0, bins − 1]`` so that agents on the far
    wall go in the last cell. The entropy (nats) is divided by ``ln(bins²)`` (``ln 100`` by
    default), so ``N`` agents score at most ``ln(min(N, bins²)) / ln(bins²)``. Computed by
    :func:`spin_envs.scenarios.coverage.spatial_entropy` on a batch of one.

    Args:
        bins: cells per axis.

    Returns:
        Entropy in ``[0, 1]``.
    """
    pos = _points("positions", positions)
    side = _positive("arena_size", arena_size)
    return float(_coverage_entropy(pos[None], side, _count("bins", bins, 2))[0])


def voronoi_areas(positions: ArrayLike, arena_size: float = 100.0, lattice: int = 32) -> NDArray[np.float64]:
    """Discrete Voronoi cell areas of the agents on an arena lattice.

    Each point of ``arena_lattice(L, lattice)`` goes to its nearest agent; an agent's area is
    its point count times ``(L / (lattice − 1))²``. An agent that owns no point has area 0.

    Returns:
        ``(N,)`` areas; their sum is ``lattice² · (L / (lattice − 1))²``.
    """
    pos = _points("positions", positions)
    points = arena_lattice(arena_size, lattice)
    _, owner = nearest_agent(points, pos)
    cell_area = (float(arena_size) / (lattice - 1)) ** 2
    return np.bincount(owner, minlength=pos.shape[0]).astype(np.float64) * cell_area


def voronoi_area_variance(positions: ArrayLike, arena_size: float = 100.0, lattice: int = 32) -> float:
    """Population variance (``ddof=0``) of :func:`voronoi_areas`, in (arena units²)²."""
    return float(np.var(voronoi_areas(positions, arena_size, lattice)))


def lloyd_cost(positions: ArrayLike, arena_size: float = 100.0, lattice: int = lloyd.LLOYD_LATTICE) -> float:
    """Lloyd (locational) coverage cost ``H``: mean squared distance to the nearest agent.

    Returns:
        ``mean_q min_i ‖q − x_i‖²`` over the lattice points ``q``; lower is better
        (:func:`spin_envs.lloyd.lloyd_cost`, the trainer's measure too).
    """
    side, points = _positive("arena_size", arena_size), _count("lattice", lattice, 2)
    return lloyd.lloyd_cost(_points("positions", positions), side, points)


def coverage_ratio(positions: ArrayLike, arena_size: float = 100.0, radius: float = 15.0, lattice: int = 64) -> float:
    """Share of the arena lattice within ``radius`` (inclusive) of some agent.

    Args:
        radius: coverage radius (the sensing radius by default).

    Returns:
        Fraction in ``[0, 1]``.
    """
    reach = _positive("radius", radius)
    dist, _ = nearest_agent(arena_lattice(arena_size, lattice), positions)
    return float(np.mean(dist <= reach))


def goal_balance(positions: ArrayLike, goals: ArrayLike) -> NDArray[np.int64]:
    """Number of agents whose nearest goal is each goal (ties to the lower goal index).

    Args:
        goals: ``(M, 2)`` goal positions.

    Returns:
        ``(M,)`` integer counts summing to ``N``.
    """
    gl = _points("goals", goals)
    pos = _points("positions", positions)
    owner = np.linalg.norm(pos[:, None, :] - gl[None, :, :], axis=-1).argmin(axis=1)
    return np.bincount(owner, minlength=gl.shape[0]).astype(np.int64)


def min_pairwise_distance(positions: ArrayLike) -> float:
    """Smallest centre distance ``min_{i<j} ‖x_i − x_j‖`` (``inf`` for a single agent)."""
    pos = _points("positions", positions)
    if pos.shape[0] < 2:
        return float("inf")
    dist, _ = cKDTree(pos).query(pos, k=2)
    return float(np.asarray(dist)[:, 1].min())


def overlap_count(positions: ArrayLike, min_distance: float = 4.0, tol: float = 1e-6) -> int:
    """Number of agent pairs closer than ``min_distance − tol`` (bodies overlapping).

    Args:
        min_distance: minimum allowed centre distance (twice the body radius).
        tol: slack that the env's body exclusion is allowed.

    Returns:
        Count of pairs ``i < j`` with ``‖x_i − x_j‖ < min_distance − tol``.
    """
    pos = _points("positions", positions)
    limit = _positive("min_distance", min_distance)
    if not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be a finite number >= 0, got {tol!r}")
    threshold = limit - float(tol)
    if threshold <= 0 or pos.shape[0] < 2:
        return 0
    pairs = cKDTree(pos).query_pairs(threshold, output_type="ndarray")
    if pairs.size == 0:
        return 0
    # query_pairs includes the radius itself; the overlap test is strict.
    gaps = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
    return int(np.count_nonzero(gaps < threshold))


def higher_is_better(scenario: Scenario) -> bool:
    """Whether the scenario's task metric improves upwards (``scenario.metric.direction``)."""
    return resolve(scenario).metric.higher_is_better


def task_metric(
    scenario: Scenario,
    positions: ArrayLike,
    targets: ArrayLike,
    arena_size: float = 100.0,
    config: WorldConfig | None = None,
) -> float:
    """The scenario's primary metric (``scenario.metric``; docs/envs.md) of one state.

    Tracking: mean target distance; Coverage: spatial entropy (``targets`` unused);
    MultiGoal: mean nearest-goal distance; a registered scenario: its own.

    Args:
        targets: ``(M, 2)`` target (``M = 1``), anchors or goals.
        config: The env's config, for a metric that reads more than the arena size;
            ``None``: the scenario's defaults at ``arena_size``.
    """
    task = resolve(scenario)
    pos, tgt = _points("positions", positions), _points("targets", targets)
    return float(_scenario_metric(task, pos[None], tgt[None], arena_size, config)[0])


def task_metric_series(
    scenario: Scenario,
    positions: ArrayLike,
    targets: ArrayLike,
    arena_size: float = 100.0,
    config: WorldConfig | None = None,
) -> NDArray[np.float64]:
    """:func:`task_metric` of ``T`` states in one call of the scenario (an episode's trace).

    Args:
        positions: ``(T, N, 2)`` agent positions.
        targets: ``(T, M, 2)`` targets at the same times.
        config: As in :func:`task_metric`.

    Returns:
        ``(T,)`` metric values, equal to :func:`task_metric` state by state.
    """
    task = resolve(scenario)
    pos = np.asarray(positions, dtype=np.float64)
    tgt = np.asarray(targets, dtype=np.float64)
    stacked = pos.ndim == tgt.ndim == 3 and pos.shape[0] == tgt.shape[0] >= 1 and pos.shape[2] == tgt.shape[2] == 2
    if not stacked or pos.shape[1] < 1 or tgt.shape[1] < 1:
        raise ValueError(
            f"positions and targets must have shapes (T, N, 2) and (T, M, 2) with T, N, M >= 1, "
            f"got {pos.shape} and {tgt.shape}"
        )
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(tgt))):
        raise ValueError("positions and targets must be finite, got NaN or inf")
    return _scenario_metric(task, pos, tgt, arena_size, config)


def _scenario_metric(
    task: scenario_base.Scenario,
    pos: NDArray[np.float64],
    tgt: NDArray[np.float64],
    arena_size: float,
    config: WorldConfig | None,
) -> NDArray[np.float64]:
    cfg = config if config is not None else _metric_config(task, pos.shape[1], arena_size)
    return np.asarray(task.task_metric(pos, tgt, cfg), dtype=np.float64)


def task_distances(
    scenario: Scenario, positions: ArrayLike, targets: ArrayLike, config: WorldConfig | None = None
) -> NDArray[np.float64]:
    """Per-agent final distances behind P90 and MAD, shape ``(N,)`` (``scenario.task_distances``).

    Tracking: to the target; MultiGoal: to the nearest goal; Coverage: to the nearest anchor.

    Args:
        targets: ``(M, 2)`` target (``M = 1``), anchors or goals.
        config: The env's config; ``None``: the scenario's defaults.
    """
    task = resolve(scenario)
    pos = _points("positions", positions)
    tgt = _points("targets", targets)
    cfg = config if config is not None else _metric_config(task, pos.shape[0], 100.0)
    return np.asarray(task.task_distances(pos[None], tgt[None], cfg)[0], dtype=np.float64)


def improvement(scenario: Scenario, initial: float, final: float) -> float:
    """The tables' ``Δ``: ``initial − final``, or ``final − initial`` where higher is better (Coverage)."""
    return resolve(scenario).metric.improvement(initial, final)
