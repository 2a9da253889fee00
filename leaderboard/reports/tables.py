"""Summary tables of each study, in the paper's layout where the paper has one.

Each builder returns ``(markdown_rows, csv_rows, columns)``: the Markdown rows carry
``mean ± std`` strings for reading, the CSV rows the plain numbers (``_std`` columns
alongside). ``±`` is the population standard deviation over seeds. Rows from
the paper (``leaderboard/data/paper_table{1,2}.csv``) follow the matching rows of this run,
marked ``paper`` in the ``Source`` column; they are shown only for the paper's
configuration (T = 120, no noise, no dropout; SPIN in ``product`` mode with the paper's mapper).
Scenario labels, metric columns and their order come from the registered scenarios
(:mod:`leaderboard.evaluation.scenarios`); a record of a scenario that is not registered is an error.

Next to the mean, every cell of the final task metric has its interquartile mean and 95%
stratified-bootstrap interval (:mod:`leaderboard.stats`): the CSV columns ``iqm``,
``iqm_ci_low`` and ``iqm_ci_high`` (Table 2, one row per N and method across scenarios:
``<scenario>iqm_of``…), beside ``scenario``, ``method``, ``coupling`` and ``variant`` as they
are written in ``results.jsonl``. Paper rows have no IQM: the paper gives no per-seed values.

Every table of ``run``, ``stress``, ``robustness`` and ``scaling`` ends with the collision-safety
columns of :mod:`leaderboard.evaluation.safety` (:func:`~leaderboard.evaluation.safety.safety_cells`); paper rows
leave them empty (the paper reports none).

The paper's tables are built here; the tables of the other studies live in
:mod:`leaderboard.reports.study_tables` (re-exported here), the cells they share in
:mod:`leaderboard.reports.table_cells`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

from leaderboard.evaluation.safety import SAFETY_COLUMNS, safety_cells
from leaderboard.evaluation.scenarios import StressColumn, ordered_scenarios, scenario_label, stress_columns
from leaderboard.evaluation.starts import PAPER
from leaderboard.methods import method_entry
from leaderboard.reports.study_tables import diagnostics_table, robustness_table, scaling_table, tensor_table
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
from leaderboard.reports.table_files import load_paper_table
from leaderboard.sandbox.factories import display_name

__all__ = [
    "TABLE1_HEADERS",
    "diagnostics_table",
    "group_records",
    "label",
    "robustness_table",
    "scaling_table",
    "stress_cells",
    "stress_table",
    "table1",
    "tensor_table",
]


#: Table 1's headers of the record fields whose mean over seeds it shows (``<field>_mean`` in
#: its CSV file), in table order; the web page names its columns by these too.
TABLE1_HEADERS: Mapping[str, str] = MappingProxyType(
    {
        "initial": "Init.",
        "final": "Final",
        "improvement": "Δ ± σ",
        "policy_entropy_final": "Policy Ent.",
        "spatial_entropy": "Spatial Ent.",
        "voronoi_variance": "Voronoi Var.",
        "path_length": "Path Len.",
    }
)


# The columns of leaderboard/data/paper_table1.csv that hold Table 1's means.
_PAPER_TABLE1 = {
    "initial": "init",
    "final": "final",
    "policy_entropy_final": "policy_entropy",
    "spatial_entropy": "spatial_entropy",
    "voronoi_variance": "voronoi_variance",
    "path_length": "path_length",
}


def _is_paper_config(r: Mapping[str, Any]) -> bool:
    # A learned method's row stays comparable with its own checkpoints; SPIN only with the paper's mapper.
    comparable = method_entry(r["policy"]).paper_comparable(r.get("variant"))
    return (
        r["steps"] == 120
        and not r.get("noise_sigma")
        and not r.get("dropout_rate")
        and r.get("coupling") in (None, "product")
        and comparable
    )


def _varying(records: Sequence[Mapping[str, Any]], fields: Sequence[str]) -> list[str]:
    return [f for f in fields if len({r.get(f) for r in records}) > 1]


def table1(records: Sequence[Mapping[str, Any]]) -> tuple[Rows, Rows, list[str]]:
    """Table 1: per scenario and method, Init., Final, Δ ± σ, Policy Ent., Spatial Ent., Voronoi Var., Path Len.

    ``Policy Ent.`` is the entropy at the last step (``policy_entropy_final``), as the paper's
    (its released prototype reports the final step); the records also hold the mean over steps.
    """
    extra = _varying(records, ["n_agents", "steps", "noise_sigma", "dropout_rate"])
    # Replayed starts (leaderboard.evaluation.starts) are always named: they change what Init. means.
    extra += ["starts"] if any(r.get("starts") for r in records) else []
    paper = {(p["scenario"], p["method"]): p for p in load_paper_table("table1")}
    md: Rows = []
    csv: Rows = []
    groups = group_records(records, lambda r: (r["scenario"], label(r), *(r.get(f) for f in extra)))
    order = scenario_rank(k[0] for k in groups)
    for key in sorted(groups, key=lambda k: order[k[0]]):
        g = groups[key]
        scenario, method = key[0], key[1]
        stats = {m: mean_std(g, m) for m in TABLE1_HEADERS}
        final_iqm = iqm_of(g)
        base = {
            "Scenario": scenario_label(scenario),
            "Method": method,
            "Source": "spin-bench",
            **{f: g[0].get(f) for f in extra},
            "Seeds": len(g),
        }
        cells: dict[str, Any] = {h: stats[m][0] for m, h in TABLE1_HEADERS.items()}
        cells[TABLE1_HEADERS["improvement"]] = pm_text(*stats["improvement"])
        md.append({**base, **_with_iqm(cells, iqm_md(final_iqm)), **safety_cells(g)[0]})
        csv.append(
            {
                **base,
                **{f"{m}_mean": s[0] for m, s in stats.items()},
                **{f"{m}_std": s[1] for m, s in stats.items()},
                **safety_cells(g)[1],
                **record_ids(g[0]),
                **iqm_csv(final_iqm),
            }
        )
        ref = paper.get((scenario, display_name(g[0]["policy"])))
        if ref is not None and all(_is_paper_config(r) for r in g) and g[0]["n_agents"] == 10:
            pbase = {**base, "Method": display_name(g[0]["policy"]), "Source": "paper", "Seeds": 5}
            if "starts" in extra:  # the paper's rows come from its own recorded starts
                pbase["starts"] = PAPER
            ref_cells = {TABLE1_HEADERS[m]: ref[key] for m, key in _PAPER_TABLE1.items()}
            ref_cells[TABLE1_HEADERS["improvement"]] = pm_text(ref["delta_mean"], ref["delta_std"])
            md.append({**pbase, **ref_cells})
            csv.append(
                {
                    **pbase,
                    "initial_mean": ref["init"],
                    "final_mean": ref["final"],
                    "improvement_mean": ref["delta_mean"],
                    "improvement_std": ref["delta_std"],
                    "policy_entropy_final_mean": ref["policy_entropy"],
                    "spatial_entropy_mean": ref["spatial_entropy"],
                    "voronoi_variance_mean": ref["voronoi_variance"],
                    "path_length_mean": ref["path_length"],
                    **record_ids(g[0]),
                    **iqm_csv(None),
                }
            )
    headers = list(_with_iqm({h: None for h in TABLE1_HEADERS.values()}, None))
    columns = ["Scenario", "Method", "Source", *extra, "Seeds", *headers, *SAFETY_COLUMNS.values()]
    return md, csv, columns


def _with_iqm(cells: Mapping[str, Any], iqm: Any) -> dict[str, Any]:
    """Table 1's cells with the IQM cell after Final, where the table shows it."""
    final = TABLE1_HEADERS["final"]
    out: dict[str, Any] = {}
    for header, value in cells.items():
        out[header] = value
        if header == final:
            out[IQM_COLUMN] = iqm
    return out


def _paper_cell(ref: Mapping[str, Any], column: StressColumn) -> tuple[float, float | None] | None:
    """The paper's ``(mean, std)`` of a Table 2 column (std ``None`` where it shows none);
    ``None`` for a scenario the paper did not run."""
    key = column.paper_key
    if column.with_std:
        return (ref[f"{key}_mean"], ref[f"{key}_std"]) if f"{key}_mean" in ref else None
    return (ref[key], None) if key in ref else None


def stress_table(records: Sequence[Mapping[str, Any]]) -> tuple[Rows, Rows, list[str]]:
    """Table 2: per N and method, the final task metric (± σ), and P90 and MAD of the distances."""
    paper = {(int(p["n_agents"]), p["method"]): p for p in load_paper_table("table2")}
    md: Rows = []
    csv: Rows = []
    groups = group_records(records, lambda r: (r["n_agents"], label(r)))
    columns = ["N", "Method", "Source", "Seeds"]
    present = ordered_scenarios(r["scenario"] for r in records)
    shown = {s: stress_columns(s) for s in present}
    for s in present:
        for c in shown[s]:
            columns += [c.header, f"{c.header} {IQM_COLUMN}"] if c.with_std else [c.header]
    columns += list(SAFETY_COLUMNS.values())
    for n, method in sorted(groups, key=lambda k: k[0]):
        g = groups[(n, method)]
        row_md: dict[str, Any] = {
            "N": n,
            "Method": method,
            "Source": "spin-bench",
            "Seeds": len({r["seed"] for r in g}),
        }
        row_csv = {**row_md, "method": g[0]["policy"], "coupling": g[0].get("coupling"), "variant": g[0].get("variant")}
        for s in present:
            sub = [r for r in g if r["scenario"] == s]
            for col, metric, with_std, _ in shown[s]:
                stat = mean_std(sub, metric) if sub else None  # (mean, std); None: no run of this scenario
                row_md[col] = None if stat is None else (pm_text(*stat) if with_std else round(stat[0], 2))
                row_csv[col] = None if stat is None else stat[0]
                if with_std:
                    row_csv[f"{col} std"] = None if stat is None else stat[1]
                    est = iqm_of(sub) if sub else None
                    row_md[f"{col} {IQM_COLUMN}"] = None if est is None else iqm_md(est)
                    row_csv.update(iqm_csv(est, f"{s}_"))
        # Safety over every scenario of the row (stress_cells has them per scenario).
        safe_md, safe_csv = safety_cells(g)
        md.append(row_md | safe_md)
        csv.append(row_csv | safe_csv)
        ref = paper.get((n, display_name(g[0]["policy"])))
        if ref is not None and all(_is_paper_config(r) for r in g):
            p_md: dict[str, Any] = {"N": n, "Method": display_name(g[0]["policy"]), "Source": "paper", "Seeds": 3}
            p_csv = {**p_md, "method": g[0]["policy"], "coupling": g[0].get("coupling"), "variant": g[0].get("variant")}
            for s in present:
                for c in shown[s]:
                    cell = _paper_cell(ref, c)  # None: the paper did not run this scenario
                    mean, std = (None, None) if cell is None else cell
                    p_md[c.header] = pm_text(mean, std) if mean is not None and std is not None else mean
                    p_csv[c.header] = mean
                    if c.with_std:
                        p_csv[f"{c.header} std"] = std
            md.append(p_md)
            csv.append(p_csv)
    return md, csv, columns


def stress_cells(records: Sequence[Mapping[str, Any]]) -> Rows:
    """Table 2 unstacked: one row per scenario, N and method, the paper's row after ours.

    Columns: ``Scenario``, ``Method``, ``Source``, ``N``, ``Seeds``, ``<metric>_mean`` (and
    ``_std`` where Table 2 shows one) for the scenario's columns of Table 2, then ``scenario``,
    ``method``, ``coupling``, ``variant``, ``iqm``, ``iqm_ci_low``, ``iqm_ci_high``.
    """
    paper = {(int(p["n_agents"]), p["method"]): p for p in load_paper_table("table2")}
    groups = group_records(records, lambda r: (r["scenario"], r["n_agents"], label(r)))
    order = scenario_rank(k[0] for k in groups)
    rows: Rows = []
    for scenario, n, method in sorted(groups, key=lambda k: (order[k[0]], k[1])):
        g = groups[(scenario, n, method)]
        shown = stress_columns(scenario)
        base = {"Scenario": scenario_label(scenario), "Method": method, "N": n}
        row: dict[str, Any] = {**base, "Source": "spin-bench", "Seeds": len({r["seed"] for r in g})}
        for _, metric, with_std, _ in shown:
            mean, std = mean_std(g, metric)
            row[f"{metric}_mean"] = mean
            if with_std:
                row[f"{metric}_std"] = std
        rows.append(row | safety_cells(g)[1] | record_ids(g[0]) | iqm_csv(iqm_of(g)))
        ref = paper.get((n, display_name(g[0]["policy"])))
        cells = [] if ref is None else [cell for cell in (_paper_cell(ref, c) for c in shown) if cell is not None]
        if len(cells) < len(shown) or not all(_is_paper_config(r) for r in g):
            continue  # the paper did not run this cell
        ref_row: dict[str, Any] = {**base, "Method": display_name(g[0]["policy"]), "Source": "paper", "Seeds": 3}
        for c, (ref_mean, ref_std) in zip(shown, cells, strict=True):
            ref_row[f"{c.field}_mean"] = ref_mean
            if c.with_std:
                ref_row[f"{c.field}_std"] = ref_std
        rows.append(ref_row | record_ids(g[0]) | iqm_csv(None))
    return rows
