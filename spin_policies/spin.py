"""SPIN: the paper's per-step pipeline (docs/spin.md), vectorised over agents and cliques.

Stages: (1) task signal, (2) frozen mapper, (3) coverage-aware modulation, (4) bounded
Radon–Nikodým reweighting of persistent amplitudes, (5) capped mutual-kNN topology and
maximal cliques, (6) clique MPS and exact one-site densities, (7) trace-distance
geometric-median reconciliation, (8) coverage post-modulation, (9) the action map.

``coupling="product"`` is the released prototype: its clique state is a product state,
so stages 6–7 return every agent's own ``|a⟩⟨a|`` and change nothing (tested to 1e-12).
``coupling="interference"`` builds a genuinely entangled χ = 2 clique state
``⊗ψ_k + β·⊗φ_k`` with mode-dependent phases, whose marginals couple the members.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from spin_policies import tensor
from spin_policies.base import BasePolicy, FloatArray, JointView, direction_weights
from spin_policies.fields import Method, repulsion
from spin_policies.mapper import load_mapper
from spin_policies.targets import assign_goals
from spin_policies.topology import Topology, build_topology

Coupling = Literal["product", "interference"]
CArray = NDArray[np.complex128]

#: Unit vectors of the cardinal behaviours ``[N, S, E, W]``.
CARDINALS = np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]])


@dataclass(frozen=True)
class ScenarioGains:
    """Per-scenario constants of stages 1 and 9.

    Attributes:
        attraction: Gain on ``goal − x`` in the signal.
        repulsion: Gain on the repulsion field in the signal.
        ring_radius: Slot ring radius around the target/goal (0 for Coverage).
        mix: Weight of the behaviour distribution against the raw signal direction.
    """

    attraction: float
    repulsion: float
    ring_radius: float
    mix: float


PAPER_GAINS: Mapping[str, ScenarioGains] = MappingProxyType(
    {
        "tracking": ScenarioGains(0.90, 0.18, 9.0, 0.75),
        "multi_goal": ScenarioGains(0.88, 0.24, 6.5, 0.65),
        "coverage": ScenarioGains(0.55, 0.70, 0.0, 0.55),
    }
)


@dataclass(frozen=True)
class SpinConfig:
    """SPIN's constants; the defaults reproduce the paper.

    Attributes:
        coupling: ``"product"`` (the prototype, a no-op tensor layer) or ``"interference"``.
        mapper: ``"paper"`` (the prototype's weak weights) or ``"trained"`` (see docs/mapper.md).
        gamma: Cap ``γ`` on the likelihood ratio ``√(ν/μ)``.
        dt: Reweighting step ``Δt``.
        repulsion_length: Length ``15`` in ``exp(−d/15)`` of the repulsion field.
        repulsion_method: How the all-pairs repulsion sum is evaluated (see
            :mod:`spin_policies.fields`): ``"auto"`` is exact for ``N ≤ 2048``.
        clique_radius: Radius ``R`` of the interaction graph.
        clique_k: Neighbour cap ``k_max`` of the interaction graph.
        coupling_strength: Branch weight ``β`` of the interference state.
        reconcile_iters: Weiszfeld iteration cap.
        reconcile_tol: Weiszfeld stopping tolerance.
        gains: Per-scenario signal and mixing constants, keyed by scenario name (the paper's
            for the three built-in scenarios); a scenario without gains is an error.
    """

    coupling: Coupling = "product"
    mapper: Literal["paper", "trained"] = "paper"
    gamma: float = 5.0
    dt: float = 0.15
    repulsion_length: float = 15.0
    repulsion_method: Method = "auto"
    clique_radius: float = 15.0
    clique_k: int = 8
    coupling_strength: float = 0.5
    reconcile_iters: int = 24
    reconcile_tol: float = 1e-6
    gains: Mapping[str, ScenarioGains] = field(default_factory=lambda: PAPER_GAINS)

    def __post_init__(self) -> None:
        if self.coupling not in ("product", "interference"):
            raise ValueError(f"coupling={self.coupling!r} is invalid: expected 'product' or 'interference'")
        if self.mapper not in ("paper", "trained"):
            raise ValueError(f"mapper={self.mapper!r} is invalid: expected 'paper' or 'trained'")
        for name in ("gamma", "dt", "repulsion_length", "clique_radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r} is invalid: expected a number > 0")
        if self.repulsion_method not in ("auto", "dense", "pairs", "mesh"):
            raise ValueError(
                f"repulsion_method={self.repulsion_method!r} is invalid: expected 'auto', 'dense', 'pairs' or 'mesh'"
            )
        if not isinstance(self.clique_k, int) or self.clique_k < 1:
            raise ValueError(f"clique_k={self.clique_k!r} is invalid: expected an integer >= 1")
        if not 0.0 <= self.coupling_strength <= 1.0:
            raise ValueError(f"coupling_strength={self.coupling_strength!r} is invalid: expected a number in [0, 1]")


def uniform_amplitudes(n: int) -> CArray:
    """Maximum-entropy amplitudes ``(n, 5)``: ``1/√5`` each."""
    return np.full((n, 5), 1.0 / np.sqrt(5.0), dtype=np.complex128)


def reweight(amplitudes: CArray, nu: FloatArray, gamma: float, dt: float) -> CArray:
    """Stage 4: ``a ← a ⊙ exp((min(√(ν/max(μ,1e−8)), γ) − 1)·Δt)``, renormalised.

    Args:
        amplitudes: ``(N, 5)`` complex current amplitudes.
        nu: ``(N, 5)`` target behaviour distribution.
        gamma: Ratio cap.
        dt: Step.

    Returns:
        ``(N, 5)`` unit-norm amplitudes (uniform where the norm fell below 1e−8).
    """
    mu = np.abs(amplitudes) ** 2
    ratio = np.minimum(np.sqrt(nu / np.maximum(mu, 1e-8)), gamma)
    a = amplitudes * np.exp((ratio - 1.0) * dt)
    norm = np.linalg.norm(a, axis=1, keepdims=True)
    dead = norm[:, 0] < 1e-8
    a = a / np.where(norm < 1e-8, 1.0, norm)
    if dead.any():
        a[dead] = 1.0 / np.sqrt(5.0)
    return a


class SpinPolicy(BasePolicy):
    """SPIN as a drop-in policy; see the module docstring for the stages."""

    config_cls = SpinConfig

    def __init__(self, context, config: SpinConfig | None = None) -> None:
        super().__init__(context, config)
        self.mapper = load_mapper(self.config.mapper)
        if self.task.name not in self.config.gains:
            raise ValueError(
                f"SPIN has no gains for scenario {self.task.name!r}: SpinConfig.gains has "
                f"{sorted(self.config.gains)}; pass gains={{**PAPER_GAINS, {self.task.name!r}: ScenarioGains(...)}}"
            )
        self.gains = self.config.gains[self.task.name]
        # What the targets are selects the goal rule, the phases and the coverage stages.
        self._kind = self.task.target_kind
        self._amplitudes = uniform_amplitudes(context.n_agents)
        self._topology: Topology | None = None

    def reset(self, seed: int | None = None) -> None:
        """Amplitudes back to uniform (SPIN is deterministic; ``seed`` is unused)."""
        super().reset(seed)
        self._amplitudes = uniform_amplitudes(self.context.n_agents)
        self._topology = None

    @property
    def amplitudes(self) -> CArray:
        """Current amplitudes ``(N, 5)`` (a copy)."""
        return self._amplitudes.copy()

    def last_topology(self) -> Topology | None:
        """The cliques of the last step."""
        return self._topology

    # ---------------------------------------------------------------- stage 1
    def signal(self, view: JointView) -> FloatArray:
        """Stage 1: the task signal ``s`` ``(N, 2)``."""
        x, ctx, g = view.positions, self.context, self.gains
        points = self.goal_points(view)  # (N, M, 2): each agent's own estimates
        rep = repulsion(x, self.config.repulsion_length, self.config.repulsion_method)
        goal = assign_goals(self._kind, x, points, g.ring_radius * ctx.scale)
        return g.attraction * (goal - x) + g.repulsion * rep

    # ------------------------------------------------------------- stages 6-7
    def clique_densities(self, amplitudes: CArray, topology: Topology, positions: FloatArray) -> CArray:
        """Stages 6–7: clique MPS densities, reconciled per agent ``(N, 5, 5)``."""
        n = len(amplitudes)
        ids, rhos = [], []
        for m, members in topology.by_size.items():  # members (B, m)
            amps = amplitudes[members]  # (B, m, 5)
            if m == 1:
                # A lone agent's clique state is its own amplitude vector.
                rho = np.einsum("bks,bkt->bkst", amps, np.conj(amps))
            else:
                rho = tensor.mps_one_site_densities_batched(self._clique_cores(amps, members, positions))
            ids.append(members.ravel())
            rhos.append(rho.reshape(-1, 5, 5))
        rho_cliques, mask = tensor.group_by_agent(np.concatenate(ids), np.concatenate(rhos), n)
        start = np.einsum("is,it->ist", amplitudes, np.conj(amplitudes))
        # Weiszfeld stops at once where every clique density is within tol of the start
        # (½‖Δ‖₁ ≤ ½√5‖Δ‖_F); this is always so in product mode, and skips the eigen-
        # decompositions there. The others go through the full reconciliation.
        frob = np.sqrt(np.einsum("icst,icst->ic", *(2 * [np.abs(rho_cliques - start[:, None])])))
        settled = np.all(~mask | (0.5 * np.sqrt(5.0) * frob <= self.config.reconcile_tol), axis=1)
        rho = start
        busy = np.flatnonzero(~settled)
        if len(busy):
            rho[busy] = tensor.reconcile_batched(
                rho_cliques[busy],
                amplitudes[busy],
                mask[busy],
                max_iter=self.config.reconcile_iters,
                tol=self.config.reconcile_tol,
            )
        return rho

    def _clique_cores(self, amps: CArray, members: NDArray[np.intp], positions: FloatArray) -> list[CArray]:
        if self.config.coupling == "product":
            return tensor.product_cores_batched(amps)
        theta = self.phases(members, positions)
        return tensor.interference_cores_batched(amps, amps * np.exp(1j * theta), self.config.coupling_strength)

    def phases(self, members: NDArray[np.intp], positions: FloatArray) -> FloatArray:
        """Mode-dependent phases ``θ`` ``(B, m, 5)`` of the interference branch.

        By the scenario's target kind: points to follow (Tracking) ``θ(pin) = π/m``; points
        to split over (MultiGoal) ``θ_k(cardinal) = kπ/m`` (``k = 1…m``, the member's place
        in its clique) and ``θ(pin) = π``; anchors (Coverage) ``θ = π`` on the cardinal
        directions that point towards the clique's other members.
        """
        b, m = members.shape
        theta = np.zeros((b, m, 5))
        if self._kind == "target":
            theta[..., 4] = np.pi / m
        elif self._kind == "goal":
            theta[..., :4] = (np.arange(1, m + 1) * np.pi / m)[None, :, None]
            theta[..., 4] = np.pi
        else:  # "anchor" (assign_goals has refused any other kind)
            x = positions[members]  # (B, m, 2)
            others = (x.sum(axis=1, keepdims=True) - x) / (m - 1)
            towards = np.einsum("bmk,ck->bmc", others - x, CARDINALS)
            theta[..., :4] = np.where(towards > 0, np.pi, 0.0)
        return theta

    # ---------------------------------------------------------------- the step
    def _act(self, view: JointView) -> tuple[FloatArray, FloatArray]:
        cfg, ctx = self.config, self.context
        coverage = self._kind == "anchor"
        s = self.signal(view)
        nu = self.mapper(s)
        if coverage:
            nu = self._coverage_modulation(nu, s)
        a = reweight(self._amplitudes, nu, cfg.gamma, cfg.dt)
        topology = build_topology(view.positions, cfg.clique_radius * ctx.scale, cfg.clique_k)
        rho = self.clique_densities(a, topology, view.positions)
        a = tensor.amplitudes_from_density(rho, a)
        self._amplitudes, self._topology = a, topology
        p = np.abs(a) ** 2
        behaviour = p / p.sum(axis=1, keepdims=True)
        if coverage:
            p = self._coverage_post_modulation(p, rho, topology.degree, s)
        return self._action(p, s), behaviour

    @staticmethod
    def _coverage_modulation(nu: FloatArray, s: FloatArray) -> FloatArray:
        """Stage 3: blend the mapper's cardinals with the signal direction; bounded pin."""
        card = nu[:, :4] / np.maximum(nu[:, :4].sum(axis=1, keepdims=True), 1e-12)
        cardinal = 0.25 * card + 0.75 * direction_weights(s)
        pin = np.clip(0.07 + 0.10 * np.exp(-np.linalg.norm(s, axis=1) / 10.0), 0.07, 0.17)[:, None]
        return np.concatenate([(1.0 - pin) * cardinal, pin], axis=1)

    @staticmethod
    def _coverage_post_modulation(p: FloatArray, rho: CArray, degree: NDArray[np.intp], s: FloatArray) -> FloatArray:
        """Stage 8: coherence- and crowding-driven blend towards the signal direction.

        The cardinal part of ``P`` is normalised, blended with ``dir(s)``, and re-joined
        with the damped pin as ``[(1 − pin)·cardinal, pin]`` (the form that reproduces
        the prototype's recorded actions).
        """
        off = np.abs(rho).sum(axis=(1, 2)) - np.abs(np.diagonal(rho, axis1=1, axis2=2)).sum(axis=1)
        coh = off / 20.0
        crowd = 1.0 - np.exp(-degree / 2.0)
        blend = np.clip(0.24 + 0.34 * coh + 0.22 * crowd, 0.24, 0.82)[:, None]
        card = p[:, :4] / np.maximum(p[:, :4].sum(axis=1, keepdims=True), 1e-12)
        cardinal = (1.0 - blend) * card + blend * direction_weights(s)
        pin = p[:, 4] * (1.0 - np.clip(0.08 + 0.24 * coh + 0.22 * crowd, 0.0, 0.65))
        return np.concatenate([(1.0 - pin[:, None]) * cardinal, pin[:, None]], axis=1)

    def _action(self, p: FloatArray, s: FloatArray) -> FloatArray:
        """Stage 9: ``P`` and the signal direction → env action ``[hold, left, right, down, up]``."""
        p = np.maximum(p, 1e-6)
        p = p / p.sum(axis=1, keepdims=True)
        norm = np.linalg.norm(s, axis=1)
        d = np.where(norm[:, None] > 1e-8, s / np.where(norm > 1e-8, norm, 1.0)[:, None], 0.0)
        mix = self.gains.mix
        mx = mix * (p[:, 2] - p[:, 3]) + (1.0 - mix) * d[:, 0]
        my = mix * (p[:, 0] - p[:, 1]) + (1.0 - mix) * d[:, 1]
        conf = np.clip(0.25 + 0.55 * p[:, :4].max(axis=1) + 0.20 * np.minimum(norm / 40.0, 1.0), 0.2, 0.95)
        mx, my = np.tanh(mx) * conf, np.tanh(my) * conf
        action = np.stack([p[:, 4], np.maximum(-mx, 0), np.maximum(mx, 0), np.maximum(-my, 0), np.maximum(my, 0)], 1)
        return np.clip(action, 0.0, 1.0)
