"""The scenario interface: everything that differs between Tracking, Coverage and MultiGoal.

A scenario is a small stateless object in the VMAS manner. It owns every fact of its task:
how targets are laid out and move, the shaped team reward and each agent's share of it,
the primary task metric with its name, direction, label and units, the lattice that Lloyd
and the Coverage reward use, and the points a goal-seeking controller heads for. The world
core, the evaluator, the tables, the trainer and the policies ask the scenario instead of
comparing names, so a new scenario is one class (see docs/envs.md, "writing your own
scenario") registered with :func:`spin_envs.register`.

Every array method works on ``E`` copies at once: positions ``(E, N, 2)``, targets
``(E, M, 2)``; it returns ``(E,)`` per-copy values (``(E, N)`` for per-agent ones).
Per-copy sampling (:meth:`Scenario.sample_task`) draws from that copy's own generator, so
copy ``e`` of a batched world is exactly the single env with the matching seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Generic, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from spin_envs import kernels
from spin_envs.config import WorldConfig

FloatArray = NDArray[np.float64]
Task = dict[str, Any]
#: A scenario's config type: its methods take that config.
C = TypeVar("C", bound=WorldConfig)


@dataclass(frozen=True)
class MetricInfo:
    """What a scenario's primary task metric is, for tables, figures and selection.

    Attributes:
        key: Machine name of the metric (``"mean_distance"``, ``"spatial_entropy"`` …).
        label: Display label of the scenario in tables and figures (the paper's names:
            ``"Tracking"``, ``"Dispersion"``, ``"Multi-Goal"``).
        description: Display name of the metric (``"mean target distance"``).
        direction: ``"min"`` if lower is better, ``"max"`` if higher is better.
        units: Units of the metric (``"arena units"`` or ``""`` for a pure number).
        column: Header of the metric's column in compact tables such as the paper's
            Table 2 (``"Track dist."``, ``"Disp. ent."``); ``""`` takes ``label``.
        short: Machine short name of the metric in column keys (``"dist"``, as in the
            paper's ``track_dist_mean``); ``""`` takes ``key``.
        of_distances: True if the metric is the mean over agents of
            :meth:`Scenario.task_distances`, so that their P90 and MAD describe its spread
            (the paper's Table 2 reports them beside it).
    """

    key: str
    label: str
    description: str
    direction: Literal["min", "max"]
    units: str = ""
    column: str = ""
    short: str = ""
    of_distances: bool = False

    @property
    def higher_is_better(self) -> bool:
        """True when the metric improves upwards."""
        return self.direction == "max"

    @property
    def arrow(self) -> str:
        """``"↓"`` (lower is better) or ``"↑"``."""
        return "↑" if self.higher_is_better else "↓"

    def improvement(self, initial: float, final: float) -> float:
        """``initial − final`` when lower is better, ``final − initial`` otherwise (positive = better)."""
        return float(final - initial) if self.higher_is_better else float(initial - final)


class Scenario(Generic[C]):
    """Base class of every scenario, generic in its config type ``C``.

    Attributes:
        name: Short name used by policies, results and the CLI (``"tracking"`` …).
        config_cls: The scenario's frozen config dataclass.
        metric: Description of the primary task metric.
        target_kind: What the targets are, for renderers and controllers: ``"target"``
            (points to follow), ``"goal"`` (points to split over) or ``"anchor"``
            (reference points of a coverage task).
        column_prefix: Machine prefix of the scenario's columns in tables and in the
            paper's data (``"track"``: ``track_dist_mean``, ``Track P90``); ``""`` takes ``name``.
    """

    name: ClassVar[str]
    config_cls: type[C]
    metric: ClassVar[MetricInfo]
    target_kind: ClassVar[Literal["target", "goal", "anchor"]] = "target"
    column_prefix: ClassVar[str] = ""

    # ------------------------------------------------------------- task
    def n_targets(self, cfg: C) -> int:
        """Number of target points ``M`` in observations and ``state()``."""
        raise NotImplementedError

    def sample_task(self, rng: np.random.Generator, cfg: C) -> Task:
        """Draw one copy's task parameters from that copy's generator.

        Returns:
            A dict of NumPy arrays or floats, the same keys and shapes for every draw.
            A static scenario returns ``{"targets": (M, 2)}``.
        """
        raise NotImplementedError

    def task_from_targets(self, targets: FloatArray, task: Task, cfg: C) -> Task:
        """A task whose targets at ``t = 0`` are ``targets`` ``(M, 2)`` (``reset`` options)."""
        return {**task, "targets": np.array(targets, dtype=np.float64)}

    def targets_at(self, task: Task, t: NDArray[np.int64], cfg: C) -> FloatArray:
        """Target points ``(E, M, 2)`` at steps ``t`` ``(E,)``, for ``E`` stacked tasks.

        Args:
            task: Each entry of :meth:`sample_task` stacked along a new leading axis ``E``.
            t: Step of each copy.
        """
        result: FloatArray = task["targets"]
        return result

    # ----------------------------------------------------------- scoring
    def task_metric(self, positions: FloatArray, targets: FloatArray, cfg: C) -> FloatArray:
        """The primary task metric ``(E,)`` of each copy's true state (see :attr:`metric`)."""
        raise NotImplementedError

    def survivor_metric(
        self, positions: FloatArray, targets: FloatArray, alive: NDArray[np.bool_], cfg: C
    ) -> FloatArray:
        """:meth:`task_metric` ``(E,)`` over each copy's surviving agents (``alive`` ``(E, N)``); NaN for none."""
        return over_survivors(self.task_metric, positions, targets, alive, cfg, np.nan)

    def survivor_reward(
        self, positions: FloatArray, targets: FloatArray, alive: NDArray[np.bool_], cfg: C
    ) -> FloatArray:
        """:meth:`reward` ``(E,)`` over each copy's surviving agents; 0 for a copy with none left."""
        return over_survivors(self.reward, positions, targets, alive, cfg, 0.0)

    def task_distances(self, positions: FloatArray, targets: FloatArray, cfg: C) -> FloatArray:
        """Per-agent distance ``(E, N)`` to the nearest target point (for P90/MAD-style summaries)."""
        return nearest_distances(positions, targets)

    def reward(self, positions: FloatArray, targets: FloatArray, cfg: C) -> FloatArray:
        """Shaped team reward ``(E,)``, shared by every agent (see the scenario docstring)."""
        raise NotImplementedError

    def agent_credit(self, positions: FloatArray, targets: FloatArray, team_reward: FloatArray, cfg: C) -> FloatArray:
        """Each agent's share ``(E, N)`` of the team reward ``(E,)``, for per-agent credit in training.

        The default credits agent ``i`` with ``R + (D − d_i) / (10·s)``, ``d_i`` its distance
        to its nearest target and ``D`` their mean: the mean over agents is exactly ``R``.
        """
        d = self.task_distances(positions, targets, cfg)
        result: FloatArray = team_reward[:, None] + (d.mean(axis=1, keepdims=True) - d) / (10.0 * cfg.scale)
        return result

    # -------------------------------------------------------- controllers
    def lattice(self, cfg: C, points_per_axis: int | None = None) -> FloatArray:
        """Arena lattice ``(P², 2)`` of ``linspace(0, L, P)`` per axis, x-major.

        Args:
            cfg: World configuration.
            points_per_axis: ``P``; ``None`` takes the scenario's own lattice
                (:attr:`~spin_envs.config.CoverageConfig.lloyd_lattice` where it has one, else 16).
        """
        p = int(points_per_axis if points_per_axis is not None else getattr(cfg, "lloyd_lattice", 16))
        return arena_lattice(cfg.arena_size, p)

    def goal_points(self, targets: FloatArray, cfg: C) -> FloatArray:
        """Points a goal-seeking controller should head for; the targets by default.

        Args:
            targets: ``(..., M, 2)`` target points; controllers pass each agent's own
                estimates ``(N, M, 2)``, so an override must keep the leading axes.
            cfg: World configuration.

        Returns:
            ``(..., G, 2)`` goal points with the same leading shape.
        """
        return targets


def arena_lattice(arena_size: float, points_per_axis: int) -> FloatArray:
    """``(P², 2)`` points of ``linspace(0, L, P)`` per axis, x-major (point ``i·P + j`` is ``(x_i, y_j)``).

    Raises:
        ValueError: if ``points_per_axis < 2``.
    """
    if isinstance(points_per_axis, bool) or int(points_per_axis) != points_per_axis or points_per_axis < 2:
        raise ValueError(f"points_per_axis={points_per_axis!r} is invalid: expected an integer >= 2")
    axis = np.linspace(0.0, float(arena_size), int(points_per_axis))
    xx, yy = np.meshgrid(axis, axis, indexing="ij")
    return np.column_stack([xx.ravel(), yy.ravel()])


def nearest_points(positions: FloatArray, points: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
    """Distance from each position to its nearest point, and that point's index (ties to the lower index).

    Args:
        positions: ``(..., N, 2)``.
        points: ``(..., M, 2)`` with the same leading shape, ``M >= 1``.

    Returns:
        ``(distances (..., N) float64, owners (..., N) int64)``.
    """
    pos = np.asarray(positions, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    lead = pos.shape[:-2]
    flat_pos = np.ascontiguousarray(pos.reshape(-1, pos.shape[-2], 2))
    flat_pts = np.ascontiguousarray(pts.reshape(-1, pts.shape[-2], 2))
    dist = np.empty(flat_pos.shape[:2])
    owner = np.empty(flat_pos.shape[:2], np.int64)
    kernels.nearest_points(flat_pos, flat_pts, dist, owner)
    return dist.reshape(*lead, pos.shape[-2]), owner.reshape(*lead, pos.shape[-2])


def nearest_distances(positions: FloatArray, points: FloatArray) -> FloatArray:
    """Distance ``(..., N)`` from each position ``(..., N, 2)`` to its nearest point ``(..., M, 2)``."""
    return nearest_points(positions, points)[0]


def over_survivors(
    score: Any, positions: FloatArray, targets: FloatArray, alive: NDArray[np.bool_], cfg: Any, empty: float
) -> FloatArray:
    """``score(positions, targets, cfg)`` ``(E,)`` of each copy over its surviving agents only.

    Copies with the same number of survivors are scored in one call (at most ``N + 1``
    calls, whatever ``E``), so that every scenario's own array code serves unchanged.

    Args:
        score: A per-copy score over stacked arrays (a scenario's ``task_metric`` or ``reward``).
        positions: ``(E, N, 2)``.
        targets: ``(E, M, 2)``.
        alive: ``(E, N)`` bool, True for a surviving agent.
        cfg: The world's config.
        empty: The value of a copy with no survivor.
    """
    if alive.all():
        return np.asarray(score(positions, targets, cfg), dtype=np.float64)
    counts = alive.sum(axis=1)
    out = np.full(len(counts), empty, dtype=np.float64)
    for count in np.unique(counts).tolist():
        if count == 0:
            continue
        rows = np.flatnonzero(counts == count)
        kept = positions[rows][alive[rows]].reshape(len(rows), count, 2)
        out[rows] = score(kept, targets[rows], cfg)
    return out


def survivor_mean(values: FloatArray, alive: NDArray[np.bool_], empty: float = np.nan) -> FloatArray:
    """Mean ``(E,)`` of ``values`` ``(E, N)`` over each copy's surviving agents (``empty`` for a copy with none)."""
    out = np.empty(values.shape[0])
    kernels.survivor_mean(np.ascontiguousarray(values, np.float64), np.ascontiguousarray(alive), float(empty), out)
    return out


def stack_tasks(tasks: list[Task]) -> Task:
    """Stack per-copy tasks (same keys) into one task with a leading ``E`` axis per entry."""
    return {key: np.stack([np.asarray(t[key]) for t in tasks]) for key in tasks[0]}


#: The parts of each env's docstring page that all scenarios share.
COMMON_DOC = """
    ## Action Space
    ``Box(0, 1, (5,), float32)`` per agent, order ``[hold, left, right, down, up]``;
    acceleration ``u = (right − left, up − down)``; ``hold`` does not move the agent.
    Finite values outside ``[0, 1]`` are clipped (``strict_actions=True`` raises).

    ## Observation Space
    ``Box(float32, (4 + 2M + 3·k_max,))`` in raw arena units: own position (2), own
    velocity (2), targets relative to the agent (2M), up to ``k_max`` nearest peers
    within ``sense_radius`` relative to the agent (2·k_max, nearest first, zero-padded),
    peer mask (k_max).

    ## Starting State
    Rejection sampling, uniform in ``[2, L − 2]²``, centre distance ≥ 4, velocities 0;
    or a given state through ``reset(options={"positions", "velocities", "targets",
    "target_path"})``.

    ## Episode End
    No termination; every agent is truncated after ``max_cycles`` (120) steps.

    ## Arguments
    Every field of the scenario's config dataclass, as a keyword
    (``spin_envs.make(id, n_agents=25, reward_mode="zero")``), plus ``render_mode``.

    ## Version History
    * v0: initial release, the paper's defaults.
"""
