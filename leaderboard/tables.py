"""Summary tables of each study, in the paper's layout where the paper has one.

Each builder returns ``(markdown_rows, csv_rows, columns)``: the Markdown rows carry
``mean ± std`` strings for reading, the CSV rows the plain numbers (``_std`` columns
alongside). ``±`` is the population standard deviation over seeds. Rows from
the paper (``leaderboard/data/paper_table{1,2}.csv``) follow the matching rows of this run,
marked ``paper`` in the ``Source`` column; they are shown only for the paper's
configuration (T = 120, no noise, no dropout; SPIN in ``product`` mode with the paper's mapper).
Scenario labels, metric columns and their order come from the registered scenarios
(:mod:`leaderboard.scenarios`); a record of a scenario that is not registered is an error.

Next to the mean, every cell of the final task metric has its interquartile mean and 95%
stratified-bootstrap interval (:mod:`leaderboard.stats`): the CSV columns ``iqm``,
``iqm_ci_low`` and ``iqm_ci_high`` (Table 2, one row per N and method across scenarios:
``<scenario>_iqm``…), beside ``scenario``, ``method``, ``coupling`` and ``variant`` as they
are written in ``results.jsonl``. Paper rows have no IQM: the paper gives no per-seed values.

Every table of ``run``, ``stress``, ``robustness`` and ``scaling`` ends with the collision-safety
columns of :mod:`leaderboard.safety` (:func:`~leaderboard.safety.safety_cells`); paper rows
leave them empty (the paper reports none).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from leaderboard.factories import display_name
from leaderboard.safety import SAFETY_COLUMNS, safety_cells
from leaderboard.scenarios import StressColumn, ordered_scenarios, scenario_label, stress_columns
from leaderboard.starts import PAPER
from leaderboard.stats import Interval, iqm_interval
from leaderboard.table_files import load_paper_table

__all__ = [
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

Rows = list[dict[str, Any]]


def label(record: Mapping[str, Any]) -> str:
    """The method label of a record (``SPIN``, ``SPIN (interference)``, ``APF``…)."""
    return display_name(record["policy"], record.get("coupling"), record.get("variant"))


def group_records(records: Iterable[Mapping[str, Any]], key: Callable[[Mapping[str, Any]], Any]) -> dict[Any, list]:
    """Records grouped by ``key``, groups in order of first appearance."""
    groups: dict[Any, list] = {}
    for r in records:
        groups.setdefault(key(r), []).append(r)
    return groups


def _stat(
    group: Sequence[Mapping[str, Any]], name: str, where: Callable[[Any], Any] = lambda r: r
) -> tuple[float, float]:
    values = np.array([float(where(r)[name]) for r in group if where(r).get(name) is not None])
    return (float(values.mean()), float(values.std(ddof=0))) if values.size else (float("nan"), float("nan"))


def _pm(mean: float, std: float, digits: int = 3) -> str:
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


#: Markdown header of the IQM cells (Table 2 prefixes it with the scenario's column).
IQM_COLUMN = "IQM [95% CI]"


def _ids(record: Mapping[str, Any]) -> dict[str, Any]:
    """The names of a row's scenario and method as ``results.jsonl`` writes them."""
    return {"scenario": record["scenario"], "method": record["policy"]} | {
        k: record.get(k) for k in ("coupling", "variant")
    }


def _iqm(group: Sequence[Mapping[str, Any]], name: str = "final") -> Interval:
    """IQM of ``name`` over the group's seeds, with its 95% stratified-bootstrap interval."""
    return iqm_interval([float(r[name]) for r in group if r.get(name) is not None])


def _iqm_csv(est: Interval | None, prefix: str = "") -> dict[str, float | None]:
    values = (None, None, None) if est is None else (est.point, est.low, est.high)
    return dict(zip((f"{prefix}iqm", f"{prefix}iqm_ci_low", f"{prefix}iqm_ci_high"), values, strict=True))


def _iqm_md(est: Interval, digits: int = 3) -> str:
    return f"{est.point:.{digits}f} [{est.low:.{digits}f}, {est.high:.{digits}f}]"


def _is_paper_config(r: Mapping[str, Any]) -> bool:
    # A MAPPO row stays comparable with its own checkpoints; SPIN only with the paper's mapper.
    variant = r.get("variant")
    comparable = variant is None or (r["policy"] == "mappo" and variant.startswith("checkpoints="))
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
    # Replayed starts (leaderboard.starts) are always named: they change what Init. means.
    extra += ["starts"] if any(r.get("starts") for r in records) else []
    paper = {(p["scenario"], p["method"]): p for p in load_paper_table("table1")}
    md: Rows = []
    csv: Rows = []
    groups = group_records(records, lambda r: (r["scenario"], label(r), *(r.get(f) for f in extra)))
    order = _scenario_rank(k[0] for k in groups)
    for key in sorted(groups, key=lambda k: order[k[0]]):
        g = groups[key]
        scenario, method = key[0], key[1]
        stats = {
            m: _stat(g, m)
            for m in (
                "initial",
                "final",
                "improvement",
                "policy_entropy_final",
                "spatial_entropy",
                "voronoi_variance",
                "path_length",
            )
        }
        final_iqm = _iqm(g)
        base = {
            "Scenario": scenario_label(scenario),
            "Method": method,
            "Source": "spin-bench",
            **{f: g[0].get(f) for f in extra},
            "Seeds": len(g),
        }
        md.append(
            {
                **base,
                "Init.": stats["initial"][0],
                "Final": stats["final"][0],
                IQM_COLUMN: _iqm_md(final_iqm),
                "Δ ± σ": _pm(*stats["improvement"]),
                "Policy Ent.": stats["policy_entropy_final"][0],
                "Spatial Ent.": stats["spatial_entropy"][0],
                "Voronoi Var.": stats["voronoi_variance"][0],
                "Path Len.": stats["path_length"][0],
                **safety_cells(g)[0],
            }
        )
        csv.append(
            {
                **base,
                **{f"{m}_mean": s[0] for m, s in stats.items()},
                **{f"{m}_std": s[1] for m, s in stats.items()},
                **safety_cells(g)[1],
                **_ids(g[0]),
                **_iqm_csv(final_iqm),
            }
        )
        ref = paper.get((scenario, display_name(g[0]["policy"])))
        if ref is not None and all(_is_paper_config(r) for r in g) and g[0]["n_agents"] == 10:
            pbase = {**base, "Method": display_name(g[0]["policy"]), "Source": "paper", "Seeds": 5}
            if "starts" in extra:  # the paper's rows come from its own recorded starts
                pbase["starts"] = PAPER
            md.append(
                {
                    **pbase,
                    "Init.": ref["init"],
                    "Final": ref["final"],
                    "Δ ± σ": _pm(ref["delta_mean"], ref["delta_std"]),
                    "Policy Ent.": ref["policy_entropy"],
                    "Spatial Ent.": ref["spatial_entropy"],
                    "Voronoi Var.": ref["voronoi_variance"],
                    "Path Len.": ref["path_length"],
                }
            )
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
                    **_ids(g[0]),
                    **_iqm_csv(None),
                }
            )
    columns = [
        "Scenario",
        "Method",
        "Source",
        *extra,
        "Seeds",
        "Init.",
        "Final",
        IQM_COLUMN,
        "Δ ± σ",
        "Policy Ent.",
        "Spatial Ent.",
        "Voronoi Var.",
        "Path Len.",
        *SAFETY_COLUMNS.values(),
    ]
    return md, csv, columns


def _scenario_rank(names: Iterable[str]) -> dict[str, int]:
    """Position of each scenario name in registration order (an unregistered one raises)."""
    return {name: i for i, name in enumerate(ordered_scenarios(names))}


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
                stat = _stat(sub, metric) if sub else None  # (mean, std); None: no run of this scenario
                row_md[col] = None if stat is None else (_pm(*stat) if with_std else round(stat[0], 2))
                row_csv[col] = None if stat is None else stat[0]
                if with_std:
                    row_csv[f"{col} std"] = None if stat is None else stat[1]
                    est = _iqm(sub) if sub else None
                    row_md[f"{col} {IQM_COLUMN}"] = None if est is None else _iqm_md(est)
                    row_csv.update(_iqm_csv(est, f"{s}_"))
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
                    p_md[c.header] = _pm(mean, std) if mean is not None and std is not None else mean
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
    order = _scenario_rank(k[0] for k in groups)
    rows: Rows = []
    for scenario, n, method in sorted(groups, key=lambda k: (order[k[0]], k[1])):
        g = groups[(scenario, n, method)]
        shown = stress_columns(scenario)
        base = {"Scenario": scenario_label(scenario), "Method": method, "N": n}
        row: dict[str, Any] = {**base, "Source": "spin-bench", "Seeds": len({r["seed"] for r in g})}
        for _, metric, with_std, _ in shown:
            mean, std = _stat(g, metric)
            row[f"{metric}_mean"] = mean
            if with_std:
                row[f"{metric}_std"] = std
        rows.append(row | safety_cells(g)[1] | _ids(g[0]) | _iqm_csv(_iqm(g)))
        ref = paper.get((n, display_name(g[0]["policy"])))
        cells = [] if ref is None else [cell for cell in (_paper_cell(ref, c) for c in shown) if cell is not None]
        if len(cells) < len(shown) or not all(_is_paper_config(r) for r in g):
            continue  # the paper did not run this cell
        ref_row: dict[str, Any] = {**base, "Method": display_name(g[0]["policy"]), "Source": "paper", "Seeds": 3}
        for c, (ref_mean, ref_std) in zip(shown, cells, strict=True):
            ref_row[f"{c.field}_mean"] = ref_mean
            if c.with_std:
                ref_row[f"{c.field}_std"] = ref_std
        rows.append(ref_row | _ids(g[0]) | _iqm_csv(None))
    return rows


def robustness_table(records: Sequence[Mapping[str, Any]]) -> tuple[Rows, Rows, list[str]]:
    """Final task metric per scenario, method and stress level, with the degradation
    relative to the method's own clean run and the shift in mean policy entropy."""
    md: Rows = []
    csv: Rows = []
    groups = group_records(records, lambda r: (r["scenario"], label(r), r["noise_sigma"], r["dropout_rate"]))
    clean = {
        (k[0], k[1]): (_stat(g, "final")[0], _stat(g, "policy_entropy")[0])
        for k, g in groups.items()
        if k[2] == 0 and k[3] == 0
    }
    for key, g in groups.items():
        scenario, method, sigma, rate = key
        mean, std = _stat(g, "final")
        final_iqm = _iqm(g)
        ent = _stat(g, "policy_entropy")[0]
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
                "Final": _pm(mean, std),
                IQM_COLUMN: _iqm_md(final_iqm),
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
                **_ids(g[0]),
                **_iqm_csv(final_iqm),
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
    order = _scenario_rank(k[0] for k in groups)
    for key in sorted(groups, key=lambda k: (order[k[0]], k[1], k[2])):
        g = groups[key]
        step = _stat(g, "controller_step_s", lambda r: r["timing"])
        loop = _stat(g, "loop_s", lambda r: r["timing"])
        final = _stat(g, "final")
        final_iqm = _iqm(g)
        base = {"Scenario": scenario_label(key[0]), "Method": key[1], "N": key[2], "Seeds": len(g)}
        md.append(
            {
                **base,
                "Controller ms/step": step[0] * 1e3,
                "Full loop s": loop[0],
                "Final": _pm(*final),
                IQM_COLUMN: _iqm_md(final_iqm),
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
                **_ids(g[0]),
                **_iqm_csv(final_iqm),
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
            m: _stat(g, m)
            for m in ("final", "clique_count_final", "clique_size_final", "policy_entropy", "path_length")
        }
        base = {"Scenario": scenario_label(scenario), "Method": method, "Seeds": len(g)}
        final_iqm = _iqm(g)
        md.append(
            {
                **base,
                "Final": _pm(*stats["final"]),
                IQM_COLUMN: _iqm_md(final_iqm),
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
                **_ids(g[0]),
                **_iqm_csv(final_iqm),
            }
        )
    columns = ["Scenario", "Method", "Seeds", "Final", IQM_COLUMN, "Cliques", "Clique size"]
    return md, csv, [*columns, "Policy Ent. (mean over T)", "Path Len."]


def tensor_table(records: Sequence[Mapping[str, Any]]) -> tuple[Rows, Rows, list[str]]:
    """MPS contraction vs explicit enumeration, per clique state and clique size."""
    md: Rows = []
    csv: Rows = []
    for (kind, m), g in group_records(records, lambda r: (r["scenario"], r["n_agents"])).items():
        mps, dense = _stat(g, "mps_s"), _stat(g, "dense_s")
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
