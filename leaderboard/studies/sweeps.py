"""The studies of the paper as lists of episode specs (one plan per CLI subcommand).

A plan only says which episodes a study needs; :func:`leaderboard.execution.parallel.run_sweep`
runs them and the tables and figures read the records back. Defaults are the paper's:

| study | scenarios | N | seeds | stress |
|---|---|---|---|---|
| ``run`` (Table 1) | all | 10 | 5 | none |
| ``stress`` (Table 2) | all | 25, 50, 75, 100 | 3 | none |
| ``robustness`` (Figs 5–6) | Tracking, MultiGoal | 10 | 5 | σ ∈ {0, .5, 1, 2, 4} at r = 0; r ∈ {0, .1, .25, .4, .6} at σ = 0 |
| ``scaling`` (Fig 4) | all | 4, 8, 10, 16, 25, 32 | 3 | none |
| ``diagnostics`` (Fig 2) | all | 10 | 5 | none |

"All" is every scenario registered when the leaderboard is imported
(``spin_envs.scenario_names()``: the three built-in ones); ``--scenarios`` takes any
registered name or id.

The default policies are SPIN, APF, CBBA, Lloyd and MAPPO; a default policy that cannot
be built for a cell (MAPPO without a checkpoint, a module not installed) is left out with
a note. A policy named explicitly is never left out: its cells fail with the reason.

With a recorded start set (``SweepConfig.starts``, :mod:`leaderboard.evaluation.starts`), the seeds are
the set's trial indices and every episode replays its recorded start and target path.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import spin_envs
from leaderboard.evaluation.arena import arena_size_for, check_fits, default_arena_size
from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.evaluation.scenarios import resolve
from leaderboard.evaluation.starts import StartSet
from leaderboard.methods import method_entry, policy_rows
from leaderboard.sandbox.factories import build_policy, is_third_party, validate_policy_name

__all__ = ["DEFAULTS", "DEFAULT_POLICIES", "Plan", "SweepConfig", "build_plan", "validate_scenario"]

DEFAULT_POLICIES: tuple[str, ...] = ("spin", "apf", "cbba", "lloyd", "mappo")
#: Every scenario registered when the leaderboard is imported: the built-in ones.
ALL_SCENARIOS: tuple[str, ...] = tuple(spin_envs.scenario_names())
#: The scenarios of the paper's Figs 5–6 (noise and dropout).
ROBUSTNESS_SCENARIOS: tuple[str, ...] = ("tracking", "multi_goal")
COUPLINGS: tuple[str, ...] = ("product", "interference")


@dataclass(frozen=True)
class SweepConfig:
    """The grid of a study.

    Attributes:
        scenarios: Scenario names (default: :data:`ALL_SCENARIOS`).
        policies: Built-in names or ``module:factory``.
        policies_explicit: Whether the user named the policies (then none is left out).
        seeds: Episode seeds.
        n_agents: Swarm sizes.
        steps: Horizon ``T``.
        noise: Observation-noise levels σ.
        dropout: Coordinate-dropout rates r.
        couplings: SPIN coupling modes (one SPIN row per mode).
        mapper: SPIN's mapper (``"paper"`` or ``"trained"``).
        mappo_checkpoints: A folder of MAPPO checkpoints ``<scenario>.pt`` to use instead of
            the shipped ones (the rows get the variant ``checkpoints=<folder>``).
        starts: Recorded starts to replay (``seeds`` are then its trial indices); ``None``:
            seeded starts.
        density: How the arena grows with ``N`` (:mod:`leaderboard.evaluation.arena`): ``"fixed"`` (the
            scenario's default arena, the paper's 100 × 100) or ``"paper"`` (``L = 100·√(N/10)``).
        arena_size: One arena side for every ``N`` instead (``None``: from ``density``).
    """

    scenarios: tuple[str, ...] = ALL_SCENARIOS
    policies: tuple[str, ...] = DEFAULT_POLICIES
    policies_explicit: bool = False
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    n_agents: tuple[int, ...] = (10,)
    steps: int = 120
    noise: tuple[float, ...] = (0.0,)
    dropout: tuple[float, ...] = (0.0,)
    couplings: tuple[str, ...] = ("product",)
    mapper: str = "paper"
    mappo_checkpoints: str | None = None
    starts: StartSet | None = None
    density: str = "fixed"
    arena_size: float | None = None


DEFAULTS: dict[str, SweepConfig] = {
    "run": SweepConfig(),
    "stress": SweepConfig(seeds=(0, 1, 2), n_agents=(25, 50, 75, 100)),
    "robustness": SweepConfig(
        scenarios=ROBUSTNESS_SCENARIOS, noise=(0.0, 0.5, 1.0, 2.0, 4.0), dropout=(0.0, 0.1, 0.25, 0.4, 0.6)
    ),
    "scaling": SweepConfig(seeds=(0, 1, 2), n_agents=(4, 8, 10, 16, 25, 32)),
    "diagnostics": SweepConfig(),
}


@dataclass
class Plan:
    """The episodes of one study and the notes about policies left out."""

    study: str
    config: SweepConfig
    specs: list[EpisodeSpec] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def validate_scenario(name: str) -> str:
    """A short scenario name from a name or a registered id.

    Raises:
        ValueError: naming the valid scenarios.
    """
    return resolve(name).name


def _probe(spec: EpisodeSpec, cache: dict[tuple[Any, ...], str | None]) -> str | None:
    """Why a default policy cannot run this cell (``None`` if it can), cached per configuration."""
    key = (spec.policy, spec.policy_options, spec.scenario, spec.n_agents, spec.arena())
    if key not in cache and method_entry(spec.policy).needs_checkpoint and not spec.policy_options:
        cache[key] = method_entry(spec.policy).missing_checkpoint(spec.scenario)
    if key not in cache:
        try:
            env = replace(spec, noise_sigma=0.0, dropout_rate=0.0).make_env()
            build_policy(spec.policy, env, dict(spec.policy_options))
            cache[key] = None
        except Exception as err:  # the reason goes into the printed note
            cache[key] = str(err).splitlines()[0] if str(err) else type(err).__name__
    return cache[key]


def _stress_levels(study: str, cfg: SweepConfig) -> list[tuple[float, float]]:
    if study == "robustness":  # one axis at a time, as in the paper's two figures
        levels = [(s, 0.0) for s in cfg.noise] + [(0.0, r) for r in cfg.dropout]
        return list(dict.fromkeys(levels))
    return list(itertools.product(cfg.noise, cfg.dropout))


def _check_starts(starts: StartSet, scenarios: Sequence[str], cfg: SweepConfig) -> None:
    """Whether the recorded ``starts`` serve every cell of ``cfg`` (``ValueError`` naming what they hold)."""
    where = f"--starts {starts.label}"
    missing = [s for s in scenarios if not starts.trials(s)]
    if missing:
        raise ValueError(f"{where} has no starts for scenario(s) {missing}: it holds {starts.scenarios()}")
    if tuple(cfg.n_agents) != (starts.n_agents,):
        sizes = " ".join(map(str, cfg.n_agents))
        raise ValueError(f"--n {sizes} is invalid with {where}: its starts have N = {starts.n_agents}")
    if not 1 <= cfg.steps <= starts.steps:
        raise ValueError(f"--steps {cfg.steps} is invalid with {where}: expected 1 … {starts.steps} (its horizon)")
    for scenario in scenarios:
        trials = starts.trials(scenario)
        beyond = [s for s in cfg.seeds if s not in trials]
        if beyond:
            raise ValueError(
                f"seeds {beyond} are invalid with {where}: seeds are trial indices, and {scenario} has trials "
                f"0 … {len(trials) - 1}"
            )


def arena_sizes(scenarios: Sequence[str], cfg: SweepConfig) -> dict[tuple[str, int], float]:
    """The arena side of every (scenario, N) of ``cfg``, each checked to hold its swarm.

    Raises:
        ValueError: naming ``--density`` or ``--arena-size`` when a swarm does not fit its arena.
    """
    flag = f"--arena-size {cfg.arena_size:g}" if cfg.arena_size is not None else f"--density {cfg.density}"
    out = {}
    for scenario, n in itertools.product(scenarios, cfg.n_agents):
        side = arena_size_for(scenario, int(n), cfg.density, cfg.arena_size)
        check_fits(scenario, int(n), side, flag)
        out[(scenario, int(n))] = side
    return out


def build_plan(study: str, cfg: SweepConfig) -> Plan:
    """The specs of ``study`` (``run``, ``stress``, ``robustness``, ``scaling``, ``diagnostics``).

    Raises:
        ValueError: on an unknown study, scenario, policy or coupling.
    """
    if study not in DEFAULTS:
        raise ValueError(f"unknown study {study!r}: expected one of {sorted(DEFAULTS)}")
    scenarios = [validate_scenario(s) for s in cfg.scenarios]
    for name in cfg.policies:
        validate_policy_name(name)
    for c in cfg.couplings:
        if c not in COUPLINGS:
            raise ValueError(f"unknown coupling {c!r}: expected one of {list(COUPLINGS)}")
    if cfg.mapper not in ("paper", "trained"):
        raise ValueError(f"unknown mapper {cfg.mapper!r}: expected 'paper' or 'trained'")
    if cfg.starts is not None:
        _check_starts(cfg.starts, scenarios, cfg)
    arenas = arena_sizes(scenarios, cfg)
    if cfg.starts is not None and any(side != default_arena_size(sc) for (sc, _), side in arenas.items()):
        raise ValueError(
            f"--starts {cfg.starts.label} is invalid with another arena: its starts lie in the default one"
        )
    plan = Plan(study, cfg)
    cache: dict[tuple[Any, ...], str | None] = {}
    left_out: dict[tuple[str, str | None, str], str] = {}
    unvouched: dict[tuple[str, str], list[str]] = {}
    rows = policy_rows(cfg.policies, cfg.couplings, cfg.mapper)
    for scenario, n, row in itertools.product(scenarios, cfg.n_agents, rows):
        for sigma, rate in _stress_levels(study, cfg):
            for seed in cfg.seeds:
                spec = EpisodeSpec(
                    scenario,
                    row["policy"],
                    int(n),
                    int(seed),
                    int(cfg.steps),
                    float(sigma),
                    float(rate),
                    row["coupling"],
                    row["variant"],
                    row["policy_options"],
                    start=None if cfg.starts is None else cfg.starts.get(scenario, int(seed)),
                    arena_size=arenas[(scenario, int(n))],
                )
                entry = method_entry(spec.policy)
                if entry.needs_checkpoint and cfg.mappo_checkpoints:
                    variant, options = entry.checkpoint_folder_row(scenario, cfg.mappo_checkpoints)
                    spec = replace(spec, variant=variant, policy_options=options)
                if not cfg.policies_explicit and not is_third_party(spec.policy):
                    reason = _probe(spec, cache)
                    if reason is not None:
                        left_out.setdefault((spec.policy, spec.coupling, f"{scenario} N={n}"), reason)
                        continue
                outside = None if spec.policy_options else entry.range_note(scenario, int(n))
                if outside is not None:
                    unvouched.setdefault((spec.policy, outside), []).append(f"{scenario} N={n}")
                plan.specs.append(spec)
    by_policy: dict[str, dict[str, list[str]]] = {}
    for (policy, _, cell), reason in left_out.items():
        by_policy.setdefault(policy, {}).setdefault(reason, []).append(cell)
    for policy, reasons in by_policy.items():
        cells = sum(len(c) for c in reasons.values())
        if cells == len(scenarios) * len(cfg.n_agents) and len(reasons) == 1:
            details = next(iter(reasons))
        else:
            details = "; ".join(f"{reason} [{', '.join(c)}]" for reason, c in reasons.items())
        where = "all cells" if cells == len(scenarios) * len(cfg.n_agents) else f"{cells} cells"
        plan.notes.append(f"note: policy {policy!r} left out ({where}): {details}")
    for (policy, reason), unvouched_cells in unvouched.items():
        plan.notes.append(
            f"note: policy {policy!r} runs outside its validated range: {reason} "
            f"[{', '.join(dict.fromkeys(unvouched_cells))}]"
        )
    return plan
