"""``spin-leaderboard faults``: every method under each of the five faults of ``spin_envs``, level by level.

The faults (docs/envs.md, "Faults"): agents that fail (``attrition_rate``), stall
(``stuck_rate``), report a false position (``byzantine_rate``), see the past (``obs_delay``)
and lose links to their peers (``link_loss``). For every scenario, method and fault, the
study runs each level of the fault alone (all others off) on the same seeds; level 0 is the
plain episode, one set of records shared by the five faults' rows (its records are those of
``spin-leaderboard run`` with the same seeds, key for key).

Every episode goes through the one evaluator and :func:`leaderboard.execution.parallel.run_sweep`,
so the study is resumable (a rerun skips the records already in ``results.jsonl``) and a
third-party ``--policy`` runs sandboxed like everywhere else. The records carry the fault in
``faults`` and in ``variant`` (``faults: attrition_rate=0.3``, so that each level has its own
key) and, under attrition, ``lost_fraction`` and ``wiped_out``; the task metric under
attrition is over the surviving agents (:mod:`leaderboard.evaluation.survivors`).

The table (:mod:`leaderboard.reports.fault_report`) gives per scenario, fault, level and method
the interquartile mean of the final task metric with its 95% stratified-bootstrap interval,
the mean fraction of the swarm lost (attrition) and the safety columns; the figure draws one
panel per fault and scenario, the IQM of each method against the level with its interval as a band.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from leaderboard.reports import fault_report
from leaderboard.studies.paper import PaperStudy
from leaderboard.studies.sweeps import ALL_SCENARIOS, DEFAULT_POLICIES, Plan, SweepConfig, build_plan
from spin_envs.config import FaultConfig, require

__all__ = ["FAULT_LEVELS", "PRESETS", "STUDY", "FaultsConfig", "fault_plan"]

#: The levels of each fault, 0 first: rates up to one half of the swarm (a swarm that loses
#: more has little left to coordinate), delays up to a twentieth of the default horizon.
FAULT_LEVELS: Mapping[str, tuple[float, ...]] = {
    "attrition_rate": (0.0, 0.1, 0.3, 0.5),
    "stuck_rate": (0.0, 0.1, 0.3, 0.5),
    "byzantine_rate": (0.0, 0.1, 0.3, 0.5),
    "obs_delay": (0, 1, 3, 6),
    "link_loss": (0.0, 0.25, 0.5, 0.75),
}


@dataclass(frozen=True)
class FaultsConfig:
    """The grid of the faults study.

    Attributes:
        scenarios: Scenario names.
        policies: Built-in names or ``module:factory``.
        policies_explicit: Whether the user named the policies (then none is left out).
        seeds: Episode seeds (the same for every level).
        n_agents: Swarm size ``N``.
        steps: Horizon ``T`` (the onsets of failures and stalls are spread over it).
        levels: ``(fault, levels)`` pairs, each fault a :class:`~spin_envs.config.FaultConfig`
            field with levels that include 0.
        couplings: SPIN coupling modes (one SPIN row each).
        mapper: SPIN's mapper.
        mappo_checkpoints: A folder of MAPPO checkpoints ``<scenario>.pt`` instead of the shipped ones.
        extra_mappo: A folder of MAPPO checkpoints ``<scenario>.pt`` (trained under faults,
            ``spin-mappo-train --set attrition_rate=…``) scored as a row of its own beside the
            default MAPPO row (``None``: no such row).
    """

    scenarios: tuple[str, ...] = ALL_SCENARIOS
    policies: tuple[str, ...] = DEFAULT_POLICIES
    policies_explicit: bool = False
    seeds: tuple[int, ...] = (0, 1, 2)
    n_agents: int = 10
    steps: int = 120
    levels: tuple[tuple[str, tuple[float, ...]], ...] = tuple(FAULT_LEVELS.items())
    couplings: tuple[str, ...] = ("product",)
    mapper: str = "paper"
    mappo_checkpoints: str | None = None
    extra_mappo: str | None = None

    def __post_init__(self) -> None:
        names = FaultConfig.field_names()
        require(bool(self.seeds), "seeds", self.seeds, "at least one seed")
        require(bool(self.levels), "levels", self.levels, "at least one fault")
        for fault, levels in self.levels:
            require(fault in names, "fault", fault, f"one of {names}")
            require(0 in levels, f"levels of {fault}", levels, "levels that include 0 (the plain episode)")
            for level in levels:
                one: dict[str, Any] = {fault: level}
                FaultConfig(**one).check_horizon(self.steps)


#: ``--preset``: ``quick``, 3 seeds of 60 steps (720 episodes with the five default methods, a
#: few minutes on 2 cores), and ``full``, 10 seeds of the default 120 steps (2,400 episodes).
PRESETS: Mapping[str, FaultsConfig] = {
    "quick": FaultsConfig(seeds=(0, 1, 2), steps=60),
    "full": FaultsConfig(seeds=tuple(range(10)), steps=120),
}


def fault_plan(cfg: FaultsConfig) -> Plan:
    """The episodes of the study: the plain grid (level 0) once, then each fault's levels above 0.

    The plain grid is :func:`~leaderboard.studies.sweeps.build_plan`'s for ``run`` (its notes
    about methods left out included); every other episode is one of those with one fault on.

    Raises:
        ValueError: on an unknown scenario, policy or coupling.
    """
    grid = SweepConfig(
        scenarios=cfg.scenarios,
        policies=cfg.policies,
        policies_explicit=cfg.policies_explicit,
        seeds=cfg.seeds,
        n_agents=(cfg.n_agents,),
        steps=cfg.steps,
        couplings=cfg.couplings,
        mapper=cfg.mapper,
        mappo_checkpoints=cfg.mappo_checkpoints,
    )
    plain = build_plan("run", grid)
    if cfg.extra_mappo is not None:
        # Left out, with a note, where the folder holds no checkpoint for a scenario.
        extra = build_plan(
            "run", replace(grid, policies=("mappo",), policies_explicit=False, mappo_checkpoints=cfg.extra_mappo)
        )
        plain.specs += extra.specs
        plain.notes += extra.notes
    plan = Plan("faults", grid, list(plain.specs), list(plain.notes))
    for fault, levels in cfg.levels:
        for level in levels:
            if level:
                plan.specs += [replace(spec, faults=((fault, level),)) for spec in plain.specs]
    return plan


#: The study's table and figure (:class:`~leaderboard.studies.base.Study`).
STUDY = PaperStudy(
    "faults",
    fault_report.fault_table,
    lambda records, out: [fault_report.degradation_figure(records, out / "degradation.png")],
    comparisons=False,
    note="\nLevel 0 is the plain episode, the same records in every fault's rows; under attrition the task "
    "metric is over the surviving agents and 'Lost' is the mean fraction of the swarm failed by the end.",
)
