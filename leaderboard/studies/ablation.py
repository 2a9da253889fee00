"""``spin-leaderboard ablation``: SPIN end to end with one stage removed or neutralised at a time.

Every variant is a set of :class:`spin_policies.spin.SpinConfig` options (its ablation
switches, docs/spin.md), run through the common evaluator like any other policy; the records
carry the variant's label in ``variant``. The table gives, per scenario and swarm size, each
variant's interquartile mean of the final task metric with its 95% stratified-bootstrap
interval (:mod:`leaderboard.stats`), and whether that interval lies wholly above or below the
full pipeline's (``better``/``worse``, by the metric's direction) or overlaps it (``≈``).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from leaderboard.evaluation import metrics as M
from leaderboard.evaluation.arena import arena_size_for
from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.evaluation.scenarios import ordered_scenarios, scenario_label
from leaderboard.stats import Interval, iqm_interval, versus
from leaderboard.studies.sweeps import ALL_SCENARIOS

__all__ = ["PRESETS", "VARIANTS", "AblationConfig", "Variant", "ablation_figure", "ablation_plan", "ablation_table"]


@dataclass(frozen=True)
class Variant:
    """One row of the ablation.

    Attributes:
        label: The ``variant`` field of its records.
        stage: The pipeline stage it touches (docs/spin.md), for the table.
        options: ``SpinConfig`` overrides, ``coupling`` included.
    """

    label: str
    stage: str
    options: tuple[tuple[str, Any], ...]

    @property
    def coupling(self) -> str:
        return str(dict(self.options).get("coupling", "product"))


FULL = "full"
#: The variants, the full pipeline first: one stage removed or neutralised at a time, then the
#: full pipeline with the interference coupling and with the trained mapper.
VARIANTS: tuple[Variant, ...] = (
    Variant(FULL, "-", ()),
    Variant("no repulsion", "1", (("signal_repulsion", False),)),
    Variant("uniform mapper", "2", (("mapper", "uniform"),)),
    Variant("signal mapper", "2", (("mapper", "signal"),)),
    Variant("no coverage modulation", "3", (("coverage_modulation", False),)),
    Variant("direct amplitudes", "4", (("reweighting", "direct"),)),
    Variant("no tensor layer", "5-7", (("tensor_layer", False),)),
    Variant("no post-modulation", "8", (("post_modulation", False),)),
    Variant("interference", "6-7", (("coupling", "interference"),)),
    Variant("trained mapper", "2", (("mapper", "trained"),)),
)
_BY_LABEL = {v.label: v for v in VARIANTS}


@dataclass(frozen=True)
class AblationConfig:
    """The grid of the ablation.

    Attributes:
        scenarios: Scenario names.
        n_agents: Swarm sizes.
        seeds: Episode seeds.
        steps: Horizon ``T``.
        variants: Variant labels (:data:`VARIANTS`); the full pipeline is always included.
        interference_seeds: Seeds of the interference row where fewer are affordable (its
            clique contraction costs ~50× the closed form at N = 100); ``None``: ``seeds``.
        density: How the arena grows with ``N`` (:mod:`leaderboard.evaluation.arena`; ``"fixed"``: the
            default 100 × 100 arena at every N).
        arena_size: One arena side for every ``N`` instead (``None``: from ``density``).
    """

    scenarios: tuple[str, ...] = ALL_SCENARIOS
    n_agents: tuple[int, ...] = (10, 100)
    seeds: tuple[int, ...] = tuple(range(10))
    steps: int = 120
    variants: tuple[str, ...] = tuple(v.label for v in VARIANTS)
    interference_seeds: tuple[int, ...] | None = None
    density: str = "fixed"
    arena_size: float | None = None

    def __post_init__(self) -> None:
        unknown = [v for v in self.variants if v not in _BY_LABEL]
        if unknown:
            raise ValueError(f"variants={unknown} is invalid: expected labels from {list(_BY_LABEL)}")
        if not self.seeds:
            raise ValueError("seeds=() is invalid: expected at least one seed")


#: ``--preset``: ``quick`` for a look, ``default`` the documented run, ``full`` 30 seeds.
PRESETS: Mapping[str, AblationConfig] = {
    "quick": AblationConfig(n_agents=(10,), seeds=(0, 1, 2)),
    "default": AblationConfig(seeds=tuple(range(10)), interference_seeds=tuple(range(3))),
    "full": AblationConfig(seeds=tuple(range(30)), interference_seeds=tuple(range(10))),
}


def ablation_plan(cfg: AblationConfig) -> list[EpisodeSpec]:
    """The episodes of the ablation: every variant × scenario × N × seed."""
    labels = [FULL] + [v for v in cfg.variants if v != FULL]
    specs = []
    for scenario, n, label in itertools.product(cfg.scenarios, cfg.n_agents, labels):
        variant = _BY_LABEL[label]
        seeds = cfg.interference_seeds if label == "interference" and cfg.interference_seeds else cfg.seeds
        options = tuple(sorted({"coupling": "product", **dict(variant.options)}.items()))
        for seed in seeds:
            specs.append(
                EpisodeSpec(
                    scenario,
                    "spin",
                    int(n),
                    int(seed),
                    int(cfg.steps),
                    coupling=variant.coupling,
                    variant=f"ablation={label}",
                    policy_options=options,
                    arena_size=arena_size_for(scenario, int(n), cfg.density, cfg.arena_size),
                )
            )
    return specs


def _label(record: Mapping[str, Any]) -> str:
    variant = str(record.get("variant") or "")
    return variant.removeprefix("ablation=") if variant.startswith("ablation=") else FULL


def _cells(records: Sequence[Mapping[str, Any]]) -> dict[tuple[str, int, str], list[float]]:
    cells: dict[tuple[str, int, str], list[float]] = {}
    # In seed order, so that the bootstrap draws the same resamples whatever order the workers finished in.
    for r in sorted(records, key=lambda r: int(r["seed"])):
        cells.setdefault((r["scenario"], int(r["n_agents"]), _label(r)), []).append(float(r["final"]))
    return cells


def _versus(est: Interval, full: Interval | None, up: bool) -> str:
    """``better``/``worse`` where the intervals are disjoint (by the metric's direction), else ``≈``."""
    return "" if full is None else versus(est, full, up)


def ablation_table(records: Sequence[Mapping[str, Any]]) -> tuple[list[dict], list[dict], list[str]]:
    """Rows per scenario, N and variant: seeds, IQM [95% CI] of the final metric, and the verdict against ``full``."""
    cells = _cells(records)
    md: list[dict] = []
    csv: list[dict] = []
    order = [v.label for v in VARIANTS]
    scenarios = ordered_scenarios({k[0] for k in cells})
    for scenario in scenarios:
        up = M.higher_is_better(scenario)
        for n in sorted({k[1] for k in cells if k[0] == scenario}):
            full_scores = cells.get((scenario, n, FULL))
            full = iqm_interval(full_scores) if full_scores else None
            for label in order:
                scores = cells.get((scenario, n, label))
                if not scores:
                    continue
                est = iqm_interval(scores)
                verdict = "" if label == FULL else _versus(est, full, up)
                base = {"Scenario": scenario_label(scenario), "N": n, "Variant": label}
                base |= {"Stage": _BY_LABEL[label].stage, "Seeds": len(scores)}
                md.append(
                    base
                    | {
                        "Final IQM [95% CI]": f"{est.point:.3f} [{est.low:.3f}, {est.high:.3f}]",
                        "vs full": verdict,
                        "Δ IQM": None if full is None or label == FULL else est.point - full.point,
                    }
                )
                csv.append(
                    base
                    | {"scenario": scenario, "mean": float(np.mean(scores)), "iqm": est.point}
                    | {"iqm_ci_low": est.low, "iqm_ci_high": est.high, "versus_full": verdict}
                )
    columns = ["Scenario", "N", "Variant", "Stage", "Seeds", "Final IQM [95% CI]", "Δ IQM", "vs full"]
    return md, csv, columns


def ablation_figure(records: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """One panel per scenario and N: each variant's IQM with its 95% interval, the full pipeline's shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = _cells(records)
    scenarios = ordered_scenarios({k[0] for k in cells})
    sizes = sorted({k[1] for k in cells})
    labels = [v.label for v in VARIANTS if any(k[2] == v.label for k in cells)]
    fig, axes = plt.subplots(
        len(sizes), len(scenarios), figsize=(4.2 * len(scenarios), 0.32 * len(labels) * len(sizes) + 1.2), squeeze=False
    )
    for (i, n), (j, scenario) in itertools.product(enumerate(sizes), enumerate(scenarios)):
        ax = axes[i][j]
        for y, label in enumerate(labels):
            scores = cells.get((scenario, n, label))
            if not scores:
                continue
            est = iqm_interval(scores)
            if label == FULL:
                ax.axvspan(est.low, est.high, color="#1f77b4", alpha=0.15, lw=0)
            ax.errorbar(
                est.point,
                y,
                xerr=[[est.point - est.low], [est.high - est.point]],
                fmt="o",
                color="#1f77b4" if label == FULL else "#333333",
                ms=4,
                capsize=2,
            )
        ax.set_yticks(range(len(labels)), labels if j == 0 else [""] * len(labels), fontsize=8)
        ax.invert_yaxis()
        arrow = "↑" if M.higher_is_better(scenario) else "↓"
        ax.set_title(f"{scenario_label(scenario)}, N = {n}", fontsize=9)
        ax.set_xlabel(f"final task metric, IQM and 95% CI ({arrow} better)", fontsize=8)
        ax.tick_params(axis="x", labelsize=8)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
