"""``spin-leaderboard ablation``: the grid, the verdicts against the full pipeline, the CLI end to end."""

from __future__ import annotations

import csv
import json

import pytest

from leaderboard.cli import main
from leaderboard.stats import Interval
from leaderboard.studies import ablation


def test_plan_has_every_variant_once_per_cell_with_its_options() -> None:
    cfg = ablation.AblationConfig(scenarios=("tracking",), n_agents=(10,), seeds=(0, 1), interference_seeds=(0,))
    specs = ablation.ablation_plan(cfg)
    assert len(specs) == 2 * (len(ablation.VARIANTS) - 1) + 1
    by_label = {s.variant: s for s in specs}
    assert dict(by_label["ablation=direct amplitudes"].policy_options) == {
        "coupling": "product",
        "reweighting": "direct",
    }
    assert by_label["ablation=interference"].coupling == "interference"
    assert dict(by_label["ablation=full"].policy_options) == {"coupling": "product"}


def test_versus_is_by_disjoint_intervals_and_the_metric_direction() -> None:
    full = Interval(10.0, 9.0, 11.0)
    assert ablation._versus(Interval(12.5, 12.0, 13.0), full, up=False) == "worse"
    assert ablation._versus(Interval(12.5, 12.0, 13.0), full, up=True) == "better"
    assert ablation._versus(Interval(8.0, 7.0, 8.5), full, up=False) == "better"
    assert ablation._versus(Interval(10.5, 10.0, 12.0), full, up=False) == "≈"


def test_unknown_variant_is_named() -> None:
    with pytest.raises(ValueError, match="variants=\\['nope'\\] is invalid"):
        ablation.AblationConfig(variants=("nope",))


@pytest.mark.slow
def test_cli_writes_table_figure_and_manifest(tmp_path) -> None:
    out = tmp_path / "abl"
    argv = ["ablation", "--preset", "quick", "--scenarios", "coverage", "--n", "6", "--seeds", "3", "--steps", "12"]
    argv += ["--variants", "full", "uniform mapper", "no post-modulation", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert [r["Variant"] for r in rows] == ["full", "uniform mapper", "no post-modulation"]
    assert all(r["Seeds"] == "3" and float(r["iqm_ci_low"]) <= float(r["iqm"]) <= float(r["iqm_ci_high"]) for r in rows)
    assert rows[0]["versus_full"] == "" and rows[1]["versus_full"] in ("better", "worse", "≈")
    assert (out / "ablation.png").stat().st_size > 1000
    assert json.loads((out / "study.json").read_text())["study"] == "ablation"
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert {r["variant"] for r in records} == {
        "ablation=full",
        "ablation=uniform mapper",
        "ablation=no post-modulation",
    }
    # A rerun reuses every episode.
    assert main(argv) == 0
    assert len((out / "results.jsonl").read_text().splitlines()) == 9


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["ablation", "--n", "0"], "argument --n: expected an integer >= 1, got '0'"),
        (["ablation", "--seeds", "-1"], "argument --seeds: expected an integer >= 1, got '-1'"),
        (["ablation", "--steps", "x"], "argument --steps: invalid literal for int() with base 10: 'x'"),
        (["ablation", "--workers", "0"], "argument --workers: expected an integer >= 1, got '0'"),
        (["budget", "--episode-timeout", "-3"], "argument --episode-timeout: expected a finite number > 0, got '-3'"),
        (["budget", "--references", "nope:"], "argument --references: policy 'nope:' is invalid"),
    ],
)
def test_bad_study_flags_are_usage_errors(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
