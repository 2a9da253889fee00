"""The study tables' ``±`` cells and ``_std`` columns hold the population std over seeds.

Every record pair below has one metric at ``mean − h`` and ``mean + h``: its population
standard deviation (``ddof=0``) is exactly ``h``, the sample one ``h·√2``. Each metric has its
own ``h``, so a cell showing another column's spread fails too.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import pytest

from leaderboard.evaluation.safety import SAFETY_METRICS
from leaderboard.reports.tables import (
    diagnostics_table,
    robustness_table,
    scaling_table,
    stress_table,
    table1,
    tensor_table,
)

PM = re.compile(r"^(-?\d+\.\d+) ± (\d+\.\d+)$")


def two_seeds(spread: Mapping[str, tuple[float, float]], **fields: Any) -> list[dict[str, Any]]:
    """Two records (seeds 0 and 1) with ``metric = mean ∓ h`` for each ``metric: (mean, h)``.

    A metric named ``timing.<name>`` goes into the record's ``timing`` dict.
    """
    base = {
        "scenario": "tracking", "policy": "apf", "coupling": None, "variant": None, "n_agents": 10,
        "steps": 120, "noise_sigma": 0.0, "dropout_rate": 0.0, **fields,
    }  # fmt: skip
    records = []
    for seed, sign in ((0, -1.0), (1, 1.0)):
        r: dict[str, Any] = {**base, "seed": seed, "timing": {}}
        for name, (mean, h) in spread.items():
            value = mean + sign * h
            if name.startswith("timing."):
                r["timing"][name.removeprefix("timing.")] = value
            else:
                r[name] = value
        records.append(r)
    return records


def pm(cell: str) -> tuple[float, float]:
    """``"12.500 ± 0.250"`` → ``(12.5, 0.25)``."""
    match = PM.match(cell)
    assert match, f"not a 'mean ± std' cell: {cell!r}"
    return float(match[1]), float(match[2])


def ours(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows measured here (not the paper's reference rows)."""
    return [r for r in rows if r.get("Source", "spin-bench") == "spin-bench"]


TABLE1_SPREAD = {
    "initial": (40.0, 0.5),
    "final": (12.0, 1.5),
    "improvement": (28.0, 2.0),
    "policy_entropy_final": (1.0, 0.125),
    "spatial_entropy": (0.5, 0.25),
    "voronoi_variance": (6000.0, 300.0),
    "path_length": (60.0, 4.0),
}


def test_table1_delta_and_std_columns_are_population_std() -> None:
    records = two_seeds(TABLE1_SPREAD) + two_seeds(TABLE1_SPREAD, scenario="coverage", policy="lloyd")
    md, csv, columns = table1(records)
    assert "Δ ± σ" in columns and len(ours(md)) == len(ours(csv)) == 2
    for row in ours(md):
        assert row["Seeds"] == 2
        assert pm(row["Δ ± σ"]) == (28.0, 2.0)  # the sample std would show 2.828
    for row in ours(csv):
        for metric, (mean, h) in TABLE1_SPREAD.items():
            assert row[f"{metric}_mean"] == pytest.approx(mean)
            assert row[f"{metric}_std"] == pytest.approx(h, rel=1e-12)
        # The safety columns (leaderboard.evaluation.safety) have a spread too.
        assert {k for k in row if k.endswith("_std")} == {f"{m}_std" for m in (*TABLE1_SPREAD, *SAFETY_METRICS)}


def test_stress_table_pm_cells_and_std_columns_are_population_std() -> None:
    distances = {"final": (9.0, 0.75), "p90": (14.0, 1.0), "mad": (3.0, 0.5)}
    records = [
        *two_seeds(distances, n_agents=25),
        *two_seeds({"final": (0.8, 0.0625)}, n_agents=25, scenario="coverage"),
        *two_seeds({k: (m + 1.0, 2 * h) for k, (m, h) in distances.items()}, n_agents=25, scenario="multi_goal"),
    ]
    md, csv, _ = stress_table(records)
    (row_md,), (row_csv,) = ours(md), ours(csv)
    assert row_md["Seeds"] == 2
    expected = {"Track dist.": (9.0, 0.75), "Disp. ent.": (0.8, 0.0625), "Multi dist.": (10.0, 1.5)}
    for col, (mean, h) in expected.items():
        assert pm(row_md[col]) == pytest.approx((mean, round(h, 3)))
        assert row_csv[col] == pytest.approx(mean) and row_csv[f"{col} std"] == pytest.approx(h, rel=1e-12)
    assert {k for k in row_csv if k.endswith(" std")} == {f"{c} std" for c in expected}
    # P90 and MAD are shown as means only.
    assert row_md["Track P90"] == 14.0 and row_md["Multi MAD"] == 4.0


def test_robustness_table_final_is_population_std() -> None:
    records = two_seeds({"final": (10.0, 1.0), "policy_entropy": (1.0, 0.1)})
    records += two_seeds({"final": (12.0, 2.5), "policy_entropy": (1.2, 0.1)}, noise_sigma=1.0)
    md, csv, _ = robustness_table(records)
    assert [pm(r["Final"]) for r in md] == [(10.0, 1.0), (12.0, 2.5)]
    assert [r["final_std"] for r in csv] == pytest.approx([1.0, 2.5], rel=1e-12)
    assert csv[1]["degradation_pct"] == pytest.approx(20.0)


def test_scaling_table_final_and_timing_std_are_population_std() -> None:
    spread = {"final": (8.0, 0.5), "timing.controller_step_s": (0.002, 0.0005), "timing.loop_s": (3.0, 0.25)}
    md, csv, _ = scaling_table(two_seeds(spread, n_agents=50))
    (row_md,), (row_csv,) = md, csv
    assert pm(row_md["Final"]) == (8.0, 0.5)
    assert row_md["Controller ms/step"] == pytest.approx(2.0)
    for name, (mean, h) in spread.items():
        key = name.removeprefix("timing.")
        assert row_csv[f"{key}_mean"] == pytest.approx(mean)
        assert row_csv[f"{key}_std"] == pytest.approx(h, rel=1e-9)


def test_diagnostics_table_final_and_std_columns_are_population_std() -> None:
    spread = {
        "final": (5.0, 0.5),
        "clique_count_final": (3.0, 1.0),
        "clique_size_final": (3.5, 0.5),
        "policy_entropy": (1.1, 0.125),
        "path_length": (70.0, 6.0),
    }
    md, csv, _ = diagnostics_table(two_seeds(spread))
    (row_md,), (row_csv,) = md, csv
    assert pm(row_md["Final"]) == (5.0, 0.5)
    for metric, (_, h) in spread.items():
        assert row_csv[f"{metric}_std"] == pytest.approx(h, rel=1e-12)


def test_tensor_table_std_columns_are_population_std() -> None:
    records = two_seeds(
        {"mps_s": (4e-5, 1e-5), "dense_s": (8e-4, 2e-4)}, scenario="product", n_agents=6, max_abs_diff=1e-12
    )
    for r in records:
        r["bond_dim"] = 1
    _, (row,), _ = tensor_table(records)
    assert row["mps_s_std"] == pytest.approx(1e-5, rel=1e-9)
    assert row["dense_s_std"] == pytest.approx(2e-4, rel=1e-9)
    assert row["speedup"] == pytest.approx(20.0)
