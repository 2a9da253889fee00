"""SPIN: the paper's per-step pipeline (docs/spin.md), vectorised over agents and cliques.

Stages: (1) task signal, (2) frozen mapper, (3) coverage-aware modulation, (4) bounded
Radon–Nikodým reweighting of persistent amplitudes, (5) capped mutual-kNN topology and
maximal cliques, (6) clique MPS and exact one-site densities, (7) trace-distance
geometric-median reconciliation, (8) coverage post-modulation, (9) the action map.

``coupling="product"`` is the released prototype: its clique state is a product state,
so stages 6–7 return every agent's own ``|a⟩⟨a|`` and change nothing (tested to 1e-12).
With ``contraction="auto"`` (the default) SPIN therefore takes that closed form and skips
the clique enumeration, the MPS and the reconciliation; ``contraction="full"`` runs them,
to time the pipeline as the paper designs it. ``coupling="interference"`` builds a
genuinely entangled χ = 2 clique state ``⊗ψ_k + β·⊗φ_k`` with mode-dependent phases, whose
marginals couple the members; it is always contracted.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from spin_envs.config import alternatives, require
from spin_policies import spin_kernels, tensor
from spin_policies.base import BasePolicy, FloatArray, JointView, control_to_distribution
from spin_policies.fields import Method, repulsion
from spin_policies.mapper import load_mapper
from spin_policies.targets import assign_goals
from spin_policies.topology import Topology, build_topology, mutual_degrees

Coupling = Literal["product", "interference"]
Contraction = Literal["auto", "full"]
MapperChoice = Literal["paper", "trained", "uniform", "signal"]
Reweighting = Literal["bounded", "direct"]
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
        contraction: How stages 6–7 reach the clique densities. ``"auto"`` takes the exact
            closed form where the clique state has one: a product state's one-site densities
            are the members' own ``|a⟩⟨a|``, every clique of an agent agrees and the
            reconciliation returns that density, so the amplitudes pass through unchanged
            (equal to ``"full"`` to 1e-12, tested); the interference state is contracted.
            ``"full"`` builds and contracts every clique's MPS and reconciles, the paper's
            pipeline as designed (to measure its cost).
        mapper: Stage 2. ``"paper"`` (the prototype's weak weights) or ``"trained"`` (see
            docs/mapper.md); for ablations, ``"uniform"`` (``ν = 1/5`` everywhere: no mapper)
            or ``"signal"`` (``ν = [(1 − 1/5)·dir(s), 1/5]``, straight from the signal).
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
        signal_repulsion: Stage 1 keeps its repulsion term (``False``: ``s = attraction·(goal − x)``).
        coverage_modulation: Stage 3 runs (it exists for anchor targets only, as Coverage's;
            ``False``: the mapper's ``ν`` goes to stage 4 as it is).
        reweighting: Stage 4. ``"bounded"``: the capped Radon–Nikodým step on persistent
            amplitudes; ``"direct"``: the amplitudes are set straight from the target measure,
            ``a = √ν``, with no memory of the previous step.
        tensor_layer: Stages 5–7 run (``False``: no interaction graph, cliques, MPS or
            reconciliation; the amplitudes pass through, and stage 8 sees the product state's
            coherence and degree 0).
        post_modulation: Stage 8 runs (anchor targets only; ``False``: ``P = |a|²``).

    The five ablation switches default to the paper's pipeline; each changes only its own
    stage (tested: at its default the actions are bit-identical to the full pipeline's).
    """

    coupling: Coupling = "product"
    contraction: Contraction = "auto"
    mapper: MapperChoice = "paper"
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
    signal_repulsion: bool = True
    coverage_modulation: bool = True
    reweighting: Reweighting = "bounded"
    tensor_layer: bool = True
    post_modulation: bool = True

    def __post_init__(self) -> None:
        choices = {
            "coupling": ("product", "interference"),
            "contraction": ("auto", "full"),
            "mapper": ("paper", "trained", "uniform", "signal"),
            "reweighting": ("bounded", "direct"),
        }
        for name, allowed in choices.items():
            value = getattr(self, name)
            require(value in allowed, name, value, alternatives(allowed))
        for name in ("signal_repulsion", "coverage_modulation", "tensor_layer", "post_modulation"):
            require(isinstance(getattr(self, name), bool), name, getattr(self, name), "True or False")
        for name in ("gamma", "dt", "repulsion_length", "clique_radius"):
            require(getattr(self, name) > 0, name, getattr(self, name), "a number > 0")
        methods = ("auto", "dense", "pairs", "mesh")
        require(self.repulsion_method in methods, "repulsion_method", self.repulsion_method, alternatives(methods))
        require(isinstance(self.clique_k, int) and self.clique_k >= 1, "clique_k", self.clique_k, "an integer >= 1")
        require(0.0 <= self.coupling_strength <= 1.0, "coupling_strength", self.coupling_strength, "a number in [0, 1]")


#: The pin weight of the ablation mappers ``"uniform"`` and ``"signal"``: the uniform share.
ABLATION_PIN = 0.2


def ablation_mapper(name: Literal["uniform", "signal"]) -> Callable[[FloatArray], FloatArray]:
    """Stage 2's neutral forms: signal ``(N, 2)`` → ``ν`` ``(N, 5)``.

    ``"uniform"`` ignores the signal (``ν = 1/5``); ``"signal"`` reads it directly,
    ``ν = [(1 − ABLATION_PIN)·dir(s), ABLATION_PIN]`` (the baselines' map).
    """
    if name == "uniform":
        return lambda s: np.full((len(s), 5), 1.0 / 5.0)
    return lambda s: control_to_distribution(s, ABLATION_PIN)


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
    return spin_kernels.reweight(
        np.ascontiguousarray(amplitudes, dtype=np.complex128), np.ascontiguousarray(nu, dtype=np.float64), gamma, dt
    )


def density_coherence(rho: CArray) -> FloatArray:
    """Off-diagonal weight ``Σ_{s≠t} |ρ_st|`` of densities ``(N, d, d)`` → ``(N,)``."""
    return np.abs(rho).sum(axis=(1, 2)) - np.abs(np.diagonal(rho, axis1=1, axis2=2)).sum(axis=1)


def product_coherence(amplitudes: CArray) -> FloatArray:
    """:func:`density_coherence` of ``|a⟩⟨a|`` without forming it: ``(Σ|a_s|)² − Σ|a_s|²`` ``(N,)``."""
    return spin_kernels.product_coherence(np.ascontiguousarray(amplitudes, dtype=np.complex128))


class SpinPolicy(BasePolicy):
    """SPIN as a drop-in policy; see the module docstring for the stages."""

    config_cls = SpinConfig

    def __init__(self, context, config: SpinConfig | None = None) -> None:
        super().__init__(context, config)
        cfg = self.config
        self.mapper = ablation_mapper(cfg.mapper) if cfg.mapper in ("uniform", "signal") else load_mapper(cfg.mapper)
        if self.task.name not in self.config.gains:
            raise ValueError(
                f"SPIN has no gains for scenario {self.task.name!r}: SpinConfig.gains has "
                f"{sorted(self.config.gains)}; pass gains={{**PAPER_GAINS, {self.task.name!r}: ScenarioGains(...)}}"
            )
        self.gains = self.config.gains[self.task.name]
        # What the targets are selects the goal rule, the phases and the coverage stages.
        self._kind = self.task.target_kind
        self._amplitudes = uniform_amplitudes(context.n_agents)
        # The product state's closed form needs no cliques (see SpinConfig.contraction).
        self._closed_form = (cfg.coupling == "product" and cfg.contraction == "auto") or not cfg.tensor_layer
        self._topology: Topology | None = None
        self._positions: FloatArray | None = None

    def reset(self, seed: int | None = None) -> None:
        """Amplitudes back to uniform (SPIN is deterministic; ``seed`` is unused)."""
        super().reset(seed)
        self._amplitudes = uniform_amplitudes(self.context.n_agents)
        self._topology = None
        self._positions = None

    @property
    def amplitudes(self) -> CArray:
        """Current amplitudes ``(N, 5)`` (a copy)."""
        return self._amplitudes.copy()

    def last_topology(self) -> Topology | None:
        """The interaction graph and cliques of the last step (``None`` before the first).

        Built from the last step's positions on first request where the step did not need it.
        """
        return None if self._positions is None else self._step_topology(self._positions)

    def _step_degree(self, positions: FloatArray) -> NDArray[np.intp]:
        """``(N,)`` degrees of this step's mutual graph; the closed form needs no edge list or cliques."""
        if self._topology is None:
            cfg = self.config
            return mutual_degrees(positions, cfg.clique_radius * self.context.scale, cfg.clique_k)
        return self._topology.degree

    def _step_topology(self, positions: FloatArray) -> Topology:
        """Stage 5 on this step's positions ``(N, 2)``, built once per step."""
        if self._topology is None:
            cfg = self.config
            self._topology = build_topology(positions, cfg.clique_radius * self.context.scale, cfg.clique_k)
        return self._topology

    # ---------------------------------------------------------------- stage 1
    def signal(self, view: JointView) -> FloatArray:
        """Stage 1: the task signal ``s`` ``(N, 2)``."""
        x, ctx, g = view.positions, self.context, self.gains
        points = self.goal_points(view)  # (N, M, 2): each agent's own estimates
        goal = assign_goals(self._kind, x, points, g.ring_radius * ctx.scale)
        if not self.config.signal_repulsion:
            return g.attraction * (goal - x)
        rep = repulsion(x, self.config.repulsion_length, self.config.repulsion_method)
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
        cfg = self.config
        coverage = self._kind == "anchor"
        s = self.signal(view)
        nu = self.mapper(s)
        if coverage and cfg.coverage_modulation:
            nu = spin_kernels.coverage_modulation(nu, s)
        if cfg.reweighting == "bounded":
            a = reweight(self._amplitudes, nu, cfg.gamma, cfg.dt)
        else:  # the target measure's own amplitudes, renormalised
            a = np.sqrt(nu / nu.sum(axis=1, keepdims=True)).astype(np.complex128)
        self._topology, self._positions = None, view.positions.copy()
        if self._closed_form:
            # Stages 6–7 map a product state's amplitudes to |a| e^{i arg a} = a: nothing to do.
            coherence = product_coherence(a) if coverage else None
        else:
            rho = self.clique_densities(a, self._step_topology(view.positions), view.positions)
            a = tensor.amplitudes_from_density(rho, a)
            coherence = density_coherence(rho) if coverage else None
        self._amplitudes = a
        p = (a * a.conj()).real
        behaviour = p / p.sum(axis=1, keepdims=True)
        if coherence is not None and cfg.post_modulation:
            # Without stages 5-7 there is no interaction graph: no agent has neighbours.
            degree = self._step_degree(view.positions) if cfg.tensor_layer else np.zeros(len(p), np.intp)
            p = spin_kernels.coverage_post_modulation(p, coherence, degree, s)
        return spin_kernels.action_map(p, s, self.gains.mix), behaviour
