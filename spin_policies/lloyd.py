"""Lloyd coverage control (Cortés, Martínez, Karataş & Bullo 2004), beyond the paper.

Every agent moves towards the centroid of its Voronoi cell clipped to the arena,
``ẋ_i = −k (x_i − c_i)`` speed-capped, the gradient flow of the coverage cost
``H = ∫ min_i ‖q − x_i‖² φ(q) dq``; its fixed points are centroidal Voronoi
tessellations, the local optima of ``H``.

**Cells and centroids.** The arena is sampled on a ``lattice × lattice`` grid of cell
centres (at least ``⌈8√N⌉`` per axis); each lattice point goes to its nearest agent
(``cKDTree``) and the centroids are density-weighted means per agent (``np.bincount``). An agent whose cell holds no
lattice point (possible only when two agents nearly coincide) keeps its position as
its centroid.

**Density.** A coverage task (anchors, ``Scenario.target_kind == "anchor"``: Coverage)
uses the uniform density, the classical Lloyd algorithm. Where the scenario's points are to
be reached (targets or goals: Tracking, MultiGoal) we generalise with a density
concentrated at its goal points, ``φ(q) = Σ_m exp(−‖q − t_m‖² / (2σ²))`` with ``σ`` =
``tracking_sigma`` (8) or ``multi_goal_sigma`` (6) (a scenario without its own ``σ`` takes
that of the built-in scenario with the same target kind); the agents then settle in a
centroidal tessellation of that density: a cluster around each target, spread over the
targets, which is what both tasks ask for.
The weights are normalised per cell in log space, so a cell far from every target,
where ``φ`` underflows, still has a well-defined centroid: its lattice points nearest
the targets, which pulls its agent towards them.

**Action.** ``u = gain·(c − x)``, capped to ``‖u‖ ≤ max_speed``, goes through the
baselines' map ``P = [(1 − pin)·dir(u), pin]``, action ``[P_pin, P_W, P_E, P_S, P_N]``.
That map keeps only the direction of ``u``; ``action_map="proportional"`` also scales
the four direction entries by ``‖u‖ / max_speed``, so that an agent slows down as it
reaches its centroid instead of circling it at full thrust.

Targets are read per agent; the density uses their consensus (the median of the
agents' estimates, :func:`~spin_policies.targets.consensus`).

**Swarm scale.** The lattice has ``64·N`` points, so the nearest-agent queries are the cost.
From ``bucket_min`` agents on (256), each block of 8 × 8 lattice points compares only the
agents that can be nearest to one of them (:func:`~spin_policies.swarm_kernels.lattice_owners`,
compiled): the same owners as the KD-tree (ties to the lower agent index), hence the same
centroids bit for bit; the density is evaluated on the lattice's axes
(:func:`lattice_log_density`, the same bits as :func:`gaussian_log_density`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from spin_envs.config import is_int, is_number, require
from spin_envs.lloyd import centroids_of_cells, voronoi_centroids
from spin_policies import swarm_kernels
from spin_policies.base import (
    BasePolicy,
    FloatArray,
    JointView,
    PolicyContext,
    control_to_distribution,
    distribution_to_action,
    per_scenario,
)
from spin_policies.targets import consensus

ActionMap = Literal["direction", "proportional"]
#: Lattice points per side of the blocks that share one candidate set of agents.
LATTICE_BLOCK = 8


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = is_number(value) and (value >= 0 if allow_zero else value > 0)
    require(ok, f"LloydConfig.{name}", value, f"a finite number {'>=' if allow_zero else '>'} 0")


@dataclass(frozen=True)
class LloydConfig:
    """Lloyd coverage configuration.

    Attributes:
        gain: ``k`` in ``u = k (c − x)``.
        max_speed: Cap on ``‖u‖`` (arena units per step, the world's speed cap 2.6).
        pin: Pin probability of the behaviour distribution.
        lattice: Lattice points per axis for the centroid integrals; at least
            ``⌈8√N⌉`` are used, so that a cell holds ~64 points at any ``N``.
        tracking_sigma: Width of the Gaussian density around the Tracking target.
        multi_goal_sigma: Width of the Gaussian density around each MultiGoal goal.
        action_map: ``"direction"`` (the baselines' map, direction only) or
            ``"proportional"`` (direction entries scaled by ``‖u‖ / max_speed``).
        bucket_min: From this many agents on, the lattice's nearest agents are found by
            compiled block search instead of a KD-tree (the same owners, faster).
    """

    gain: float = 0.8
    max_speed: float = 2.6
    pin: float = 0.05
    lattice: int = 64
    tracking_sigma: float = 8.0
    multi_goal_sigma: float = 6.0
    action_map: ActionMap = "direction"
    bucket_min: int = 256

    def __post_init__(self) -> None:
        for name in ("gain", "max_speed", "tracking_sigma", "multi_goal_sigma"):
            _positive(name, getattr(self, name))
        _positive("pin", self.pin, allow_zero=True)
        require(self.pin < 1, "LloydConfig.pin", self.pin, "a number in [0, 1)")
        require(is_int(self.lattice) and self.lattice >= 2, "LloydConfig.lattice", self.lattice, "an integer >= 2")
        require(
            is_int(self.bucket_min) and self.bucket_min >= 1,
            "LloydConfig.bucket_min",
            self.bucket_min,
            "an integer >= 1",
        )
        require(
            self.action_map in ("direction", "proportional"),
            "LloydConfig.action_map",
            self.action_map,
            "'direction' or 'proportional'",
        )

    def sigmas(self) -> dict[str, float]:
        """The density widths per built-in scenario whose points are to be reached (:func:`~spin_policies.base.per_scenario`)."""
        return {"tracking": self.tracking_sigma, "multi_goal": self.multi_goal_sigma}


def lattice_axis(arena_size: float, lattice: int) -> FloatArray:
    """Cell-centre coordinates ``(lattice,)`` along one side of ``[0, L]``."""
    return np.asarray((np.arange(lattice) + 0.5) * (arena_size / lattice), dtype=np.float64)


def lattice_points(arena_size: float, lattice: int) -> FloatArray:
    """Centres of a ``lattice × lattice`` grid of cells over ``[0, L]²``: ``(lattice², 2)``, point ``ix·lattice + iy``."""
    return _grid(lattice_axis(arena_size, lattice))


def _grid(axis: FloatArray) -> FloatArray:
    """The points ``axis × axis`` ``(G², 2)``, point ``ix·G + iy``."""
    return np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)


def gaussian_log_density(points: FloatArray, centres: FloatArray, sigma: float) -> FloatArray:
    """``log Σ_m exp(−‖q − t_m‖² / 2σ²)`` ``(Q,)`` at ``points`` ``(Q, 2)``, centres ``(M, 2)``."""
    diff = points[:, None, :] - centres[None, :, :]
    z = -np.einsum("qmk,qmk->qm", diff, diff) / (2.0 * sigma**2)
    top = z.max(axis=1)
    return top + np.log(np.exp(z - top[:, None]).sum(axis=1))


def lattice_log_density(axis: FloatArray, centres: FloatArray, sigma: float) -> FloatArray:
    """:func:`gaussian_log_density` on the points of the lattice ``axis × axis`` (:func:`lattice_points`), ``(G²,)``.

    The squared distances are sums of per-axis squares, so the ``(G², M, 2)`` differences
    are never built; every number is computed as there (the same bits; with eight centres or
    more, NumPy's pairwise sum is that function's own, so it is called).
    """
    if len(centres) >= 8:  # NumPy sums eight or more numbers pairwise: take its own route
        return gaussian_log_density(_grid(axis), centres, sigma)
    scale = 2.0 * sigma**2
    z = []
    for cx, cy in centres:  # one (G²,) array per centre: a reduction over a short last axis is slow
        dx, dy = axis - cx, axis - cy
        z.append((-(dx[:, None] * dx[:, None] + dy[None, :] * dy[None, :])).ravel() / scale)
    top = functools.reduce(np.maximum, z)
    # Summed left to right, as NumPy sums a row of fewer than eight numbers.
    return top + np.log(functools.reduce(np.add, [np.exp(zm - top) for zm in z]))


class LloydPolicy(BasePolicy):
    """Lloyd coverage control, with a target-concentrated density where targets are to be reached.

    Stateless; see the module docstring. ``centroids`` holds the last step's ``(N, 2)`` centroids.

    Args:
        context: What the policy knows of the env.
        config: A :class:`LloydConfig`; ``None`` takes the defaults.
    """

    config_cls = LloydConfig

    def __init__(self, context: PolicyContext, config: LloydConfig | None = None) -> None:
        super().__init__(context, config)
        side = max(self.config.lattice, math.ceil(8 * math.sqrt(context.n_agents)))
        self._axis = lattice_axis(context.arena_size, side)
        self._points = lattice_points(context.arena_size, side)
        self._blocks = context.n_agents >= self.config.bucket_min
        self.centroids: FloatArray | None = None
        # Anchors of a coverage task: uniform density; points to reach: a Gaussian of width σ.
        uniform = self.task.target_kind == "anchor"
        self.sigma: float | None = (
            None if uniform else float(per_scenario(self.config.sigmas(), self.task, "LloydConfig"))
        )

    def log_density(self, view: JointView) -> FloatArray | None:
        """The log-density on the lattice ``(Q,)``; ``None`` (uniform) for a coverage task."""
        if self.sigma is None:
            return None
        centres = consensus(self.goal_points(view))
        if self._blocks:
            return lattice_log_density(self._axis, centres, self.sigma)
        return gaussian_log_density(self._points, centres, self.sigma)

    def _act(self, view: JointView) -> tuple[FloatArray, FloatArray]:
        cfg, x = self.config, view.positions
        if self._blocks:
            owner = swarm_kernels.lattice_owners(
                np.ascontiguousarray(x[:, 0]), np.ascontiguousarray(x[:, 1]), self._axis, LATTICE_BLOCK
            )
            self.centroids = centroids_of_cells(x, self._points, owner, self.log_density(view))
        else:
            self.centroids = voronoi_centroids(x, self._points, self.log_density(view))
        u = cfg.gain * (self.centroids - x)
        speed = np.sqrt(np.einsum("ij,ij->i", u, u))
        u *= np.minimum(1.0, cfg.max_speed / np.maximum(speed, 1e-12))[:, None]
        p = control_to_distribution(u, cfg.pin)
        drive = p
        if cfg.action_map == "proportional":
            drive = p.copy()
            drive[:, :4] *= (np.minimum(speed, cfg.max_speed) / cfg.max_speed)[:, None]
        return distribution_to_action(drive), p
