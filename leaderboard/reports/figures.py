"""The paper's figures, drawn from result records with matplotlib's Agg backend.

Every function takes the records of one study and a destination path, and returns the path.
Colours follow the method, the same in every figure. Curves are means over seeds; bands and
error bars are one population standard deviation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from leaderboard.evaluation.scenarios import (  # noqa: E402
    metric_axis_label,
    ordered_scenarios,
    resolve,
    scenario_label,
    stress_columns,
)
from leaderboard.reports.table_files import load_paper_table  # noqa: E402
from leaderboard.reports.tables import group_records, label  # noqa: E402

__all__ = [
    "diagnostics_figure",
    "dropout_figure",
    "method_colours",
    "noise_figure",
    "run_figure",
    "scaling_figure",
    "stress_figure",
    "tensor_figure",
]

Records = Sequence[Mapping[str, Any]]
_PALETTE = {
    "SPIN": "#1f77b4",
    "APF": "#d62728",
    "CBBA": "#2ca02c",
    "Lloyd": "#9467bd",
    "MAPPO": "#ff7f0e",
    "Random": "#7f7f7f",
    "CBBA-local": "#17becf",
}
_EXTRA = ["#8c564b", "#e377c2", "#bcbd22", "#17becf", "#aec7e8", "#ffbb78"]


def method_colours(labels: Sequence[str]) -> dict[str, str]:
    """The colour of each method label, the same as in every figure of the leaderboard."""
    out, spare = {}, iter(_EXTRA * 4)
    for name in labels:
        out[name] = _PALETTE.get(name) or next(spare)
    return out


def _scenarios(records: Records) -> list[str]:
    """The records' scenarios in registration order (one panel each)."""
    return ordered_scenarios(r["scenario"] for r in records)


def _zoom_if_clustered(ax: Any, values: Sequence[float]) -> None:
    """Zoom the y axis onto ``values`` when they all lie far from zero (a bounded score such
    as the spatial entropy, whose bars would otherwise look alike), else leave it from zero."""
    low, high = min(values), max(values)
    if low > 0.5 * high > 0:
        pad = 0.15 * (high - low) + 0.02 * high
        ax.set_ylim(low - pad, high + pad)


def _methods(records: Records) -> list[str]:
    return list(dict.fromkeys(label(r) for r in records))


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    arr = np.asarray(values, dtype=float)
    return float(arr.mean()), float(arr.std(ddof=0))


def _final_by_n(ax: Any, records: list[dict], colour: Any, method: str) -> None:
    """One method's final task metric against N: mean ± σ over seeds, as error bars."""
    by_n = group_records(records, lambda r: r["n_agents"])
    ns = sorted(by_n)
    stats = [_mean_std([r["final"] for r in by_n[n]]) for n in ns]
    ax.errorbar(
        ns, [m for m, _ in stats], yerr=[sd for _, sd in stats], marker="o", capsize=3, color=colour, label=method
    )


def _save(fig: plt.Figure, path: str | Path, bottom: float = 0.0) -> Path:
    # Leave room for the suptitle at the top and the shared legend (``bottom``) below.
    fig.tight_layout(rect=(0, bottom, 1, 0.95))
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return target


def _plain_log(ax: Any) -> None:
    """Log-scaled y axis with plain tick labels (``200``, ``0.5``) rather than ``2×10²``."""
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    # Minor labels at 2× and 5× only, so that several decades stay readable.
    ax.yaxis.set_minor_formatter(
        matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}" if v > 0 and f"{v:e}"[0] in "25" else "")
    )
    ax.tick_params(axis="y", which="minor", labelsize=7)


def _legend(fig: plt.Figure, axes: Any, ncol: int | None = None) -> float:
    """One legend below the panels for every labelled artist; returns the height it takes (figure fraction)."""
    handles: dict[str, Any] = {}
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    labels = sorted(handles, key=lambda k: k.endswith("(paper)"))  # our curves first, the paper's after
    if labels:
        ncol = ncol or min(len(labels), 6)
        rows = -(-len(labels) // ncol)
        fig.legend(
            [handles[k] for k in labels],
            labels,
            loc="lower center",
            ncol=ncol,
            frameon=False,
            bbox_to_anchor=(0.5, 0.0),
        )
        return (0.05 + 0.25 * rows) / fig.get_figheight()  # about 0.25 inch per legend row
    return 0.0


def run_figure(records: Records, path: str | Path) -> Path:
    """Table 1 as bars: final task metric per method (± σ), the paper's value as a black diamond."""
    scenarios, methods = _scenarios(records), _methods(records)
    colours = method_colours(methods)
    paper = {(p["scenario"], p["method"]): p["final"] for p in load_paper_table("table1")}
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.6 * len(scenarios), 3.8), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        sub = [r for r in records if r["scenario"] == scenario]
        groups = group_records(sub, label)
        names = [m for m in methods if m in groups]
        stats = [_mean_std([r["final"] for r in groups[m]]) for m in names]
        x = np.arange(len(names))
        ax.bar(x, [s[0] for s in stats], yerr=[s[1] for s in stats], color=[colours[m] for m in names], capsize=3)
        initial = float(np.mean([r["initial"] for r in sub]))
        ax.axhline(initial, color="0.4", ls="--", lw=1, label="initial (mean)")
        px = [(i, paper[(scenario, m)]) for i, m in enumerate(names) if (scenario, m) in paper]
        if px:
            ax.scatter(*zip(*px, strict=True), marker="D", color="k", zorder=3, label="paper")
        ax.set_xticks(x, names, rotation=20)
        ax.set_title(scenario_label(scenario))
        ax.set_ylabel(f"final {metric_axis_label(scenario)}")
        _zoom_if_clustered(
            ax, [s[0] - s[1] for s in stats] + [s[0] + s[1] for s in stats] + [initial] + [v for _, v in px]
        )
    bottom = _legend(fig, axes)
    fig.suptitle(f"Table 1: final task metric, N = {records[0]['n_agents']}, {len({r['seed'] for r in records})} seeds")
    return _save(fig, path, bottom)


def stress_figure(records: Records, path: str | Path) -> Path:
    """Table 2 as curves: final task metric vs N per method (± σ); the paper's values dashed."""
    scenarios, methods = _scenarios(records), _methods(records)
    colours = method_colours(methods)
    paper = load_paper_table("table2")
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.6 * len(scenarios), 3.8), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        column = f"{stress_columns(scenario)[0].paper_key}_mean"  # absent for a scenario the paper did not run
        for method, g in group_records([r for r in records if r["scenario"] == scenario], label).items():
            _final_by_n(ax, g, colours[method], method)
            ref = sorted((p["n_agents"], p[column]) for p in paper if p["method"] == method and column in p)
            if ref:
                ax.plot(
                    *zip(*ref, strict=True),
                    ls="--",
                    marker="x",
                    color=colours[method],
                    alpha=0.6,
                    label=f"{method} (paper)",
                )
        ax.set_title(scenario_label(scenario))
        ax.set_xlabel("N agents")
        ax.set_ylabel(f"final {metric_axis_label(scenario)}")
        ax.grid(alpha=0.3)
    bottom = _legend(fig, axes, ncol=4)
    fig.suptitle("Table 2: crowded-swarm stress test (arena 100 × 100)")
    return _save(fig, path, bottom)


def overlap_figure(records: Records, path: str | Path) -> Path:
    """Body-overlap events per episode against N, per method (mean ± σ over seeds; log scale where they span decades)."""
    scenarios, methods = _scenarios(records), _methods(records)
    colours = method_colours(methods)
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.6 * len(scenarios), 3.8), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        for method, g in group_records([r for r in records if r["scenario"] == scenario], label).items():
            by_n = group_records([r for r in g if r.get("overlap_events") is not None], lambda r: r["n_agents"])
            ns = sorted(by_n)
            stats = [_mean_std([r["overlap_events"] for r in by_n[n]]) for n in ns]
            means, sds = [m for m, _ in stats], [sd for _, sd in stats]
            ax.errorbar(ns, means, yerr=sds, marker="o", capsize=3, color=colours[method], label=method)
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_title(scenario_label(scenario))
        ax.set_xlabel("N agents")
        ax.set_ylabel("overlap events per episode")
        ax.grid(alpha=0.3)
    bottom = _legend(fig, axes, ncol=4)
    fig.suptitle("Collision safety: overlapping body pairs summed over the steps (arena 100 × 100)")
    return _save(fig, path, bottom)


def _level_curves(records: Records, scenario: str, axis: str, fixed: str) -> dict[str, tuple[list, list, list, list]]:
    """Per method: levels, final means, final stds, mean entropies, along one stress axis."""
    out = {}
    sub = [r for r in records if r["scenario"] == scenario and not r[fixed]]
    for method, g in group_records(sub, label).items():
        by_level = group_records(g, lambda r: r[axis])
        levels = sorted(by_level)
        finals = [_mean_std([r["final"] for r in by_level[x]]) for x in levels]
        ents = [float(np.mean([r["policy_entropy"] for r in by_level[x]])) for x in levels]
        out[method] = (levels, [f[0] for f in finals], [f[1] for f in finals], ents)
    return out


def noise_figure(records: Records, path: str | Path) -> Path:
    """Fig. 5: task degradation relative to each method's noise-free run (top) and entropy shift (bottom) vs σ."""
    scenarios, methods = _scenarios(records), _methods(records)
    colours = method_colours(methods)
    fig, axes = plt.subplots(2, len(scenarios), figsize=(4.8 * len(scenarios), 6.4), squeeze=False, sharex=True)
    for col, scenario in enumerate(scenarios):
        for method, (levels, finals, _, ents) in _level_curves(
            records, scenario, "noise_sigma", "dropout_rate"
        ).items():
            if 0.0 not in levels:
                continue
            i0 = levels.index(0.0)
            sign = -1.0 if resolve(scenario).metric.higher_is_better else 1.0  # degradation is positive
            axes[0, col].plot(
                levels,
                [sign * (f / finals[i0] - 1) * 100 for f in finals],
                marker="o",
                color=colours[method],
                label=method,
            )
            axes[1, col].plot(levels, [e - ents[i0] for e in ents], marker="o", color=colours[method], label=method)
        axes[0, col].set_title(scenario_label(scenario))
        axes[0, col].set_ylabel("task degradation vs σ = 0 (%)")
        axes[1, col].set_ylabel("policy-entropy shift (nats)")
        axes[1, col].set_xlabel("observation noise σ")
        for ax in axes[:, col]:
            ax.axhline(0, color="0.5", lw=0.8)
            ax.grid(alpha=0.3)
    bottom = _legend(fig, axes)
    fig.suptitle("Fig. 5: Gaussian observation noise (measured levels only)")
    return _save(fig, path, bottom)


def dropout_figure(records: Records, path: str | Path) -> Path:
    """Fig. 6: final task metric (± σ) vs retained bandwidth 1 − r."""
    scenarios, methods = _scenarios(records), _methods(records)
    colours = method_colours(methods)
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.8 * len(scenarios), 3.8), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        for method, (levels, finals, stds, _) in _level_curves(
            records, scenario, "dropout_rate", "noise_sigma"
        ).items():
            ax.errorbar(
                [1 - x for x in levels], finals, yerr=stds, marker="o", capsize=3, color=colours[method], label=method
            )
        ax.set_title(scenario_label(scenario))
        ax.set_xlabel("retained bandwidth 1 − r")
        ax.set_ylabel(f"final {metric_axis_label(scenario)}")
        ax.invert_xaxis()
        ax.grid(alpha=0.3)
    bottom = _legend(fig, axes)
    fig.suptitle("Fig. 6: coordinate dropout")
    return _save(fig, path, bottom)


def scaling_figure(records: Records, path: str | Path) -> Path:
    """Fig. 4: controller-step and full-loop runtime vs N (top), final task metrics vs N (bottom)."""
    scenarios, methods = _scenarios(records), _methods(records)
    colours = method_colours(methods)
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.2), squeeze=False)
    timing = [
        ("controller_step_s", 1e3, "controller step (ms)"),
        ("loop_s", 1.0, "full loop, T steps (s)"),
        ("controller_step_s", None, "controller step per agent (µs)"),
    ]
    for ax, (name, scale, ylabel) in zip(axes[0], timing, strict=True):
        for method, g in group_records(records, label).items():
            by_n = group_records(g, lambda r: r["n_agents"])
            ns = sorted(by_n)
            ys = [np.mean([r["timing"][name] * (scale or 1e6 / n) for r in by_n[n]]) for n in ns]
            ax.plot(ns, ys, marker="o", color=colours[method], label=method)
        ax.set_xlabel("N agents")
        ax.set_ylabel(ylabel)
        _plain_log(ax)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].set_title("runtime (mean over scenarios and seeds)")
    # The grid always has 3 columns; with fewer scenarios the last panels stay empty.
    for ax, scenario in zip(axes[1], scenarios, strict=False):
        for method, g in group_records([r for r in records if r["scenario"] == scenario], label).items():
            _final_by_n(ax, g, colours[method], method)
        ax.set_title(scenario_label(scenario))
        ax.set_xlabel("N agents")
        ax.set_ylabel(f"final {metric_axis_label(scenario)}")
        ax.grid(alpha=0.3)
    for ax in axes[1, len(scenarios) :]:
        ax.set_visible(False)
    bottom = _legend(fig, axes)
    fig.suptitle("Fig. 4: scaling with the number of agents")
    return _save(fig, path, bottom)


def tensor_figure(records: Records, path: str | Path) -> Path:
    """Fig. 3: one-site densities by MPS vs enumeration: runtime (top) and speed-up (bottom) vs clique size."""
    states = list(dict.fromkeys(r["scenario"] for r in records))
    fig, axes = plt.subplots(2, len(states), figsize=(4.6 * len(states), 6.4), squeeze=False, sharex=True)
    for col, state in enumerate(states):
        by_m = group_records([r for r in records if r["scenario"] == state], lambda r: r["n_agents"])
        ms = sorted(by_m)
        mps = [_mean_std([r["mps_s"] * 1e6 for r in by_m[m]]) for m in ms]
        dense = [_mean_std([r["dense_s"] * 1e6 for r in by_m[m]]) for m in ms]
        bond = max(r["bond_dim"] for r in by_m[ms[0]] + by_m[ms[-1]])
        ax = axes[0, col]
        ax.errorbar(ms, [s[0] for s in mps], yerr=[s[1] for s in mps], marker="o", capsize=3, label="MPS environments")
        ax.errorbar(
            ms, [s[0] for s in dense], yerr=[s[1] for s in dense], marker="s", capsize=3, label="explicit enumeration"
        )
        _plain_log(ax)
        ax.set_title(f"{state} clique state (χ ≤ {bond})")
        ax.set_ylabel("one-site densities (µs)")
        ax.grid(alpha=0.3, which="both")
        ax = axes[1, col]
        ax.plot(ms, [d[0] / p[0] for d, p in zip(dense, mps, strict=True)], marker="o", color="k")
        ax.axhline(1, color="0.5", lw=0.8, ls="--")
        _plain_log(ax)
        ax.set_ylabel("speed-up (enumeration / MPS)")
        ax.set_xlabel("clique size m")
        ax.set_xticks(ms)
        ax.grid(alpha=0.3, which="both")
    bottom = _legend(fig, axes[0, :1])
    fig.suptitle("Fig. 3: tensor core, MPS contraction vs explicit enumeration (d = 5)")
    return _save(fig, path, bottom)


def _band(ax: Any, traces: list[list[float]], colour: str, method: str) -> None:
    arr = np.asarray(traces, dtype=float)
    mean, std = arr.mean(axis=0), arr.std(axis=0)
    t = np.arange(arr.shape[1])
    ax.plot(t, mean, color=colour, label=method, lw=1.5)
    ax.fill_between(t, mean - std, mean + std, color=colour, alpha=0.15, lw=0)


def diagnostics_figure(records: Records, scenario: str, path: str | Path) -> Path:
    """Fig. 2 for one scenario: task metric, clique count, mean clique size and mean policy entropy
    over time; final positions of the first seed; improvement vs path length per episode."""
    sub = [r for r in records if r["scenario"] == scenario]
    methods = _methods(sub)
    colours = method_colours(methods)
    groups = group_records(sub, label)
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.6))
    panels = [
        ("task", metric_axis_label(scenario)),
        ("clique_count", "clique count"),
        ("clique_size", "mean clique size"),
        ("policy_entropy", "mean policy entropy (nats)"),
    ]
    for ax, (name, title) in zip([axes[0, 0], axes[0, 1], axes[0, 2], axes[1, 0]], panels, strict=True):
        for method in methods:
            _band(ax, [r["traces"][name] for r in groups[method]], colours[method], method)
        ax.set_title(title)
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
    ax = axes[1, 1]
    first = min(r["seed"] for r in sub)
    size = sub[0].get("arena_size", 100.0)
    for method in methods:
        r = next((r for r in groups[method] if r["seed"] == first), groups[method][0])
        pos = np.asarray(r["traces"]["final_positions"])
        ax.scatter(pos[:, 0], pos[:, 1], s=22, color=colours[method], label=method, alpha=0.8)
    targets = np.asarray(sub[0]["traces"]["final_targets"])
    ax.scatter(targets[:, 0], targets[:, 1], marker="*", s=160, color="k", label="targets / anchors")
    ax.set_xlim(0, size)
    ax.set_ylim(0, size)
    ax.set_aspect("equal")
    ax.set_title(f"final positions, seed {first}")
    ax = axes[1, 2]
    for method in methods:
        g = groups[method]
        ax.scatter([r["path_length"] for r in g], [r["improvement"] for r in g], color=colours[method], label=method)
    ax.set_xlabel("mean path length per agent")
    ax.set_ylabel("improvement Δ")
    ax.set_title("improvement vs motion budget (one dot per seed)")
    ax.grid(alpha=0.3)
    bottom = _legend(fig, axes)
    fig.suptitle(
        f"Fig. 2 diagnostics: {scenario_label(scenario)}, N = {sub[0]['n_agents']}, "
        f"{len({r['seed'] for r in sub})} seeds (mean ± σ)"
    )
    return _save(fig, path, bottom)
