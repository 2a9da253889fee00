"""Comparisons between the methods of a study: probability of improvement and performance profiles.

Built from the records of any sweep study (``run``, ``stress``, ``robustness``, ``scaling``,
``diagnostics``) on the final task metric, oriented by the scenario's direction (a lower
distance, a higher entropy is better). A *task* is one configuration of a scenario (N, T,
σ, r); its *runs* are the seeds. Written beside the study's tables:

- ``probability_of_improvement.csv``: per scenario and ordered pair of methods ``(X, Y)``,
  ``P(X better than Y)`` over the tasks both ran, with its 95% stratified-bootstrap interval
  (``scenario, method_x, method_y, tasks, runs_x, runs_y, probability, ci_low, ci_high``);
- ``probability_of_improvement.png``: one matrix per scenario;
- ``performance_profiles.csv`` / ``.png``: per scenario and method, the fraction of episodes
  better than each threshold ``τ`` with its 95% band (``scenario, method, tau, fraction,
  ci_low, ci_high``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from leaderboard.evaluation import metrics as M
from leaderboard.evaluation.scenarios import metric_axis_label, ordered_scenarios, scenario_label
from leaderboard.reports.figures import method_colours  # the same colour per method as every other figure
from leaderboard.reports.table_files import write_table
from leaderboard.reports.tables import group_records, label
from leaderboard.stats import CONFIDENCE, probability_of_improvement_tasks, score_distribution_tasks

__all__ = [
    "PROFILE_POINTS",
    "improvement_figure",
    "improvement_rows",
    "profile_figure",
    "profile_rows",
    "write_comparisons",
]

Records = Sequence[Mapping[str, Any]]
Rows = list[dict[str, Any]]
#: Thresholds per performance profile, evenly spaced over the scenario's observed range.
PROFILE_POINTS = 101
_TASK_FIELDS = ("n_agents", "steps", "noise_sigma", "dropout_rate")


def _by_scenario(records: Records) -> dict[str, dict[str, dict[tuple[Any, ...], list[float]]]]:
    """scenario -> method label -> task (N, T, σ, r) -> final metric of each seed."""
    out: dict[str, dict[str, dict[tuple[Any, ...], list[float]]]] = {}
    for r in records:
        if r.get("final") is None:
            continue
        task = tuple(r.get(f) for f in _TASK_FIELDS)
        out.setdefault(r["scenario"], {}).setdefault(label(r), {}).setdefault(task, []).append(float(r["final"]))
    return {s: out[s] for s in ordered_scenarios(out)}


def _scenario_title(scenario: str) -> str:
    return f"{scenario_label(scenario)}: final {metric_axis_label(scenario)}"


def improvement_rows(records: Records, *, seed: int = 0) -> Rows:
    """``P(X better than Y)`` for every scenario and ordered pair of methods that share a task.

    ``P(Y better than X) = 1 − P(X better than Y)`` holds for the estimate and for each
    bootstrap replicate, so each unordered pair is resampled once and its mirror derived.
    """
    rows: Rows = []
    for scenario, methods in _by_scenario(records).items():
        up = M.higher_is_better(scenario)
        names = list(methods)
        for i, x in enumerate(names):
            for y in names[i + 1 :]:
                common = [t for t in methods[x] if t in methods[y]]
                if not common:
                    continue
                tx, ty = [methods[x][t] for t in common], [methods[y][t] for t in common]
                est = probability_of_improvement_tasks(tx, ty, higher_is_better=up, seed=seed)
                runs = (sum(map(len, tx)), sum(map(len, ty)))
                for (a, b), (na, nb), (p, lo, hi) in (
                    ((x, y), runs, (est.point, est.low, est.high)),
                    ((y, x), runs[::-1], (1.0 - est.point, 1.0 - est.high, 1.0 - est.low)),
                ):
                    rows.append(
                        {
                            "scenario": scenario,
                            "method_x": a,
                            "method_y": b,
                            "tasks": len(common),
                            "runs_x": na,
                            "runs_y": nb,
                            "probability": p,
                            "ci_low": lo,
                            "ci_high": hi,
                        }
                    )
    return rows


def profile_rows(records: Records, *, points: int = PROFILE_POINTS, seed: int = 0) -> Rows:
    """Score distributions (performance profiles) per scenario and method, on a shared τ grid."""
    rows: Rows = []
    for scenario, methods in _by_scenario(records).items():
        up = M.higher_is_better(scenario)
        values = np.concatenate([np.asarray(v) for tasks in methods.values() for v in tasks.values()])
        taus = np.linspace(values.min(), values.max(), points) if values.max() > values.min() else values[:1]
        for method, tasks in methods.items():
            frac, low, high = score_distribution_tasks(list(tasks.values()), taus, higher_is_better=up, seed=seed)
            rows += [
                {
                    "scenario": scenario,
                    "method": method,
                    "tau": float(t),
                    "fraction": float(f),
                    "ci_low": lo,
                    "ci_high": hi,
                }
                for t, f, lo, hi in zip(taus, frac, low.tolist(), high.tolist(), strict=True)
            ]
    return rows


def _axes(n: int, width: float, height: float) -> tuple[Any, Any]:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, n, figsize=(width * n, height), squeeze=False, layout="constrained")
    return fig, axes[0]


def _save(fig: Any, path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return target


def improvement_figure(rows: Rows, path: str | Path) -> Path:
    """One matrix per scenario: row X, column Y, cell ``P(X better than Y)`` with its interval."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = _axes(max(len(scenarios), 1), 4.8, 4.4)
    for ax, scenario in zip(axes, scenarios, strict=False):
        sub = [r for r in rows if r["scenario"] == scenario]
        names = list(dict.fromkeys([r["method_x"] for r in sub] + [r["method_y"] for r in sub]))
        grid = np.full((len(names), len(names)), np.nan)
        for r in sub:
            grid[names.index(r["method_x"]), names.index(r["method_y"])] = r["probability"]
        image = ax.imshow(grid, cmap="RdBu", vmin=0.0, vmax=1.0)
        for r in sub:
            i, j = names.index(r["method_x"]), names.index(r["method_y"])
            dark = abs(r["probability"] - 0.5) > 0.3
            text = f"{r['probability']:.2f}\n[{r['ci_low']:.2f}, {r['ci_high']:.2f}]"
            ax.text(j, i, text, ha="center", va="center", fontsize=7, color="white" if dark else "black")
        ax.set_xticks(range(len(names)), names, rotation=30, ha="right")
        ax.set_yticks(range(len(names)), names)
        ax.set_xlabel("Y")
        ax.set_ylabel("X")
        ax.set_title(_scenario_title(scenario), fontsize=10)
    fig.colorbar(image, ax=list(axes), shrink=0.8, label="P(X better than Y)")
    fig.suptitle(f"Probability of improvement, {CONFIDENCE:.0%} stratified-bootstrap intervals")
    return _save(fig, path)


def profile_figure(rows: Rows, path: str | Path) -> Path:
    """One panel per scenario: the fraction of episodes better than τ, per method, with its band."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    colours = method_colours(list(dict.fromkeys(r["method"] for r in rows)))
    fig, axes = _axes(max(len(scenarios), 1), 4.6, 3.6)
    for ax, scenario in zip(axes, scenarios, strict=False):
        for method, g in group_records([r for r in rows if r["scenario"] == scenario], lambda r: r["method"]).items():
            tau = [r["tau"] for r in g]
            ax.plot(tau, [r["fraction"] for r in g], color=colours[method], label=method, drawstyle="steps-post")
            ax.fill_between(
                tau, [r["ci_low"] for r in g], [r["ci_high"] for r in g], color=colours[method], alpha=0.15, step="post"
            )
        up = M.higher_is_better(scenario)
        ax.set_xlabel(f"threshold τ on the final {metric_axis_label(scenario)}")
        ax.set_ylabel(f"fraction of episodes {'>' if up else '<'} τ")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(_scenario_title(scenario), fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Performance profiles (score distributions), {CONFIDENCE:.0%} bands")
    return _save(fig, path)


def write_comparisons(records: Records, out: str | Path, *, figures: bool = True) -> list[Path]:
    """Write the CSVs (and, unless ``figures`` is false, the PNGs) of the module docstring into ``out``.

    Returns:
        The files written; none when the records hold no final task metric.
    """
    folder = Path(out)
    improvement, profiles = improvement_rows(records), profile_rows(records)
    written: list[Path] = []
    if improvement:
        written.append(write_table(folder / "probability_of_improvement.csv", improvement))
        if figures:
            written.append(improvement_figure(improvement, folder / "probability_of_improvement.png"))
    if profiles:
        written.append(write_table(folder / "performance_profiles.csv", profiles))
        if figures:
            written.append(profile_figure(profiles, folder / "performance_profiles.png"))
    return written
