"""Summary tables of the studies beyond the paper's: robustness, scaling, diagnostics and the tensor-core benchmark.

Same contract as :mod:`leaderboard.reports.tables`: each builder returns ``(markdown_rows, csv_rows,
columns)``, ``±`` the population standard deviation over seeds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from leaderboard.evaluation.safety import SAFETY_COLUMNS, safety_cells
from leaderboard.evaluation.scenarios import scenario_label
from leaderboard.reports.table_cells import (
    IQM_COLUMN,
    Rows,
    group_records,
    iqm_csv,
    iqm_md,
    iqm_of,
    label,
    mean_std,
    pm_text,
    record_ids,
    scenario_rank,
)


def robustness_table(records: Sequence[Mapping[str, Any]]) -> tuple[Rows, Rows, list[str]]:
    """Final task metric per scenario, method and stress level, with the degradation
    relative to the method's own clean run and the shift in mean policy entropy."""
    md: Rows = []
    csv: Rows = []
    groups = group_records(records, lambda r: (r["scenario"], label(r), r["noise_sigma"], r["dropout_rate"]))
    clean = {
        (k[0], k[1]): (mean_std(g, "final")[0], mean_std(g, "policy_entropy")[0])
        for k, g in groups.items()
        if k[2] == 0 and k[3] == 0
    }
    for key, g in groups.items():
        scenario, method, sigma, rate = key
        mean, std = mean_std(g, "final")
        final_iqm = iqm_of(g)
        ent = mean_std(g, "policy_entropy")[0]
        ref = clean.get((scenario, method))
        degradation = (mean / ref[0] - 1.0) * 100.0 if ref and ref[0] else None
        shift = ent - ref[1] if ref else None
        base = {
            "Scenario": scenario_label(scenario),
            "Method": method,
            "σ": sigma,
            "r": rate,
            "Seeds": len(g),
        }
        md.append(
            {
                **base,
                "Final": pm_text(mean, std),
                IQM_COLUMN: iqm_md(final_iqm),
                "Degradation %": degradation,
                "Policy Ent.": ent,
                "Ent. shift": shift,
                **safety_cells(g)[0],
            }
        )
        csv.append(
            {
                **base,
                "final_mean": mean,
                "final_std": std,
                "degradation_pct": degradation,
                "policy_entropy_mean": ent,
                "entropy_shift": shift,
                **safety_cells(g)[1],
                **record_ids(g[0]),
                **iqm_csv(final_iqm),
            }
        )
    columns = [
        "Scenario",
        "Method",
        "σ",
        "r",
        "Seeds",
        "Final",
        IQM_COLUMN,
        "Degradation %",
        "Policy Ent.",
        "Ent. shift",
        *SAFETY_COLUMNS.values(),
    ]
    return md, csv, columns


def scaling_table(records: Sequence[Mapping[str, Any]]) -> tuple[Rows, Rows, list[str]]:
    """Controller-step and full-loop runtime, and the final task metric, per N, scenario and method."""
    md: Rows = []
    csv: Rows = []
    groups = group_records(records, lambda r: (r["scenario"], label(r), r["n_agents"]))
    order = scenario_rank(k[0] for k in groups)
    for key in sorted(groups, key=lambda k: (order[k[0]], k[1], k[2])):
        g = groups[key]
        step = mean_std(g, "controller_step_s", lambda r: r["timing"])
        loop = mean_std(g, "loop_s", lambda r: r["timing"])
        final = mean_std(g, "final")
        final_iqm = iqm_of(g)
        base = {"Scenario": scenario_label(key[0]), "Method": key[1], "N": key[2], "Seeds": len(g)}
        md.append(
            {
                **base,
                "Controller ms/step": step[0] * 1e3,
                "Full loop s": loop[0],
                "Final": pm_text(*final),
                IQM_COLUMN: iqm_md(final_iqm),
                **safety_cells(g)[0],
            }
        )
        csv.append(
            {
                **base,
                "controller_step_s_mean": step[0],
                "controller_step_s_std": step[1],
                "loop_s_mean": loop[0],
                "loop_s_std": loop[1],
                "final_mean": final[0],
                "final_std": final[1],
                **safety_cells(g)[1],
                **record_ids(g[0]),
                **iqm_csv(final_iqm),
            }
        )
    columns = ["Scenario", "Method", "N", "Seeds", "Controller ms/step", "Full loop s", "Final", IQM_COLUMN]
    return md, csv, [*columns, *SAFETY_COLUMNS.values()]


def diagnostics_table(records: Sequence[Mapping[str, Any]]) -> tuple[Rows, Rows, list[str]]:
    """Final task metric, final cliques, mean policy entropy and path length per scenario and method."""
    md: Rows = []
    csv: Rows = []
    for (scenario, method), g in group_records(records, lambda r: (r["scenario"], label(r))).items():
        stats = {
            m: mean_std(g, m)
            for m in ("final", "clique_count_final", "clique_size_final", "policy_entropy", "path_length")
        }
        base = {"Scenario": scenario_label(scenario), "Method": method, "Seeds": len(g)}
        final_iqm = iqm_of(g)
        md.append(
            {
                **base,
                "Final": pm_text(*stats["final"]),
                IQM_COLUMN: iqm_md(final_iqm),
                "Cliques": stats["clique_count_final"][0],
                "Clique size": stats["clique_size_final"][0],
                "Policy Ent. (mean over T)": stats["policy_entropy"][0],
                "Path Len.": stats["path_length"][0],
            }
        )
        csv.append(
            {
                **base,
                **{f"{m}_mean": s[0] for m, s in stats.items()},
                **{f"{m}_std": s[1] for m, s in stats.items()},
                **record_ids(g[0]),
                **iqm_csv(final_iqm),
            }
        )
    columns = ["Scenario", "Method", "Seeds", "Final", IQM_COLUMN, "Cliques", "Clique size"]
    return md, csv, [*columns, "Policy Ent. (mean over T)", "Path Len."]


def tensor_table(records: Sequence[Mapping[str, Any]]) -> tuple[Rows, Rows, list[str]]:
    """MPS contraction vs explicit enumeration, per clique state and clique size."""
    md: Rows = []
    csv: Rows = []
    for (kind, m), g in group_records(records, lambda r: (r["scenario"], r["n_agents"])).items():
        mps, dense = mean_std(g, "mps_s"), mean_std(g, "dense_s")
        err = max(float(r["max_abs_diff"]) for r in g)
        bond = max(int(r["bond_dim"]) for r in g)
        row = {"State": kind, "Clique size": m, "χ": bond, "Draws": len(g)}
        md.append(
            {
                **row,
                "MPS µs": mps[0] * 1e6,
                "Enumeration µs": dense[0] * 1e6,
                "Speed-up": dense[0] / mps[0],
                "max |Δρ|": f"{err:.1e}",
            }
        )
        csv.append(
            {
                **row,
                "mps_s_mean": mps[0],
                "mps_s_std": mps[1],
                "dense_s_mean": dense[0],
                "dense_s_std": dense[1],
                "speedup": dense[0] / mps[0],
                "max_abs_diff": err,
            }
        )
    return md, csv, ["State", "Clique size", "χ", "Draws", "MPS µs", "Enumeration µs", "Speed-up", "max |Δρ|"]
