"""``--preset full``: each study's grid with more seeds, as docs/leaderboard.md's table of presets says."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import pytest

from leaderboard.cli import build_parser, sweep_config
from leaderboard.studies import ablation, budget
from leaderboard.studies.presets import FULL_SEEDS, PRESET_STUDIES, preset_config
from leaderboard.studies.sweeps import DEFAULTS, build_plan

DOCS = Path(__file__).resolve().parents[2] / "docs" / "leaderboard.md"


def _documented() -> dict[str, dict[str, str]]:
    """The rows of the table under "## Presets" in docs/leaderboard.md, by study."""
    text = DOCS.read_text(encoding="utf-8")
    section = text[text.index("\n## Presets") :]
    section = section[: section.index("\n## ", 1)]
    lines = [ln for ln in section.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = [dict(zip(header, (c.strip() for c in ln.strip("|").split("|")), strict=True)) for ln in lines[2:]]
    return {r["study"].strip("`"): r for r in rows}


def _number(text: str) -> int:
    return int(text.replace(",", ""))


@pytest.mark.parametrize("study", PRESET_STUDIES)
def test_full_preset_is_the_default_grid_with_more_seeds(study: str) -> None:
    cfg = sweep_config(build_parser().parse_args([study, "--preset", "full"]))
    assert cfg.seeds == tuple(range(FULL_SEEDS[study])) and len(cfg.seeds) >= 30
    default = DEFAULTS[study]
    assert replace(cfg, seeds=default.seeds, policies_explicit=False) == default
    assert sweep_config(build_parser().parse_args([study])) == replace(default, policies_explicit=False)


@pytest.mark.parametrize("study", PRESET_STUDIES)
def test_full_preset_expands_to_what_the_docs_say(study: str) -> None:
    row = _documented()[study]
    assert f"spin-leaderboard {study} --preset full" in row["command"]
    assert _number(row["seeds"]) == FULL_SEEDS[study]
    # Per method, so that the count does not depend on where a MAPPO checkpoint serves.
    one = replace(preset_config(study, "full"), policies=("apf",), policies_explicit=True)
    assert len(build_plan(study, one).specs) == _number(row["episodes per method"])


def test_documented_ablation_and_budget_presets() -> None:
    rows = _documented()
    full = ablation.PRESETS["full"]
    assert _number(rows["ablation"]["seeds"]) == len(full.seeds) == 30
    assert len(ablation.ablation_plan(full)) == _number(rows["ablation"]["episodes"])
    assert "spin-leaderboard ablation --preset full" in rows["ablation"]["command"]
    assert _number(rows["budget"]["seeds"]) == budget.PRESET_SEEDS["full"] == 30


def test_flags_apply_on_top_of_the_preset() -> None:
    cfg = sweep_config(build_parser().parse_args(["stress", "--preset", "full", "--seeds", "4", "--n", "25"]))
    assert (cfg.seeds, cfg.n_agents) == ((0, 1, 2, 3), (25,))
    cfg = sweep_config(build_parser().parse_args(["robustness", "--preset", "full", "--first-seed", "100"]))
    assert cfg.seeds == tuple(range(100, 130))


def test_unknown_presets_are_refused(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(ValueError, match=r"preset='huge' is invalid: expected one of \['default', 'full'\]"):
        preset_config("run", "huge")
    with pytest.raises(ValueError, match=r"study='diagnostics' has no full preset"):
        preset_config("diagnostics", "full")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["diagnostics", "--preset", "full"])
    capsys.readouterr()
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--help"])
    assert re.search(r"--preset \{default,full\}", capsys.readouterr().out)
