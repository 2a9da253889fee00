"""The faults study: its plan (level 0 is the plain grid, key for key), the episodes' keys and
records under faults (the survivors' metric, the fraction lost), its table and figure, and the
command end to end (resumable, a third-party policy sandboxed beside the built-in ones)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from leaderboard.evaluation.episode_spec import EpisodeSpec, fault_label, method_variant
from leaderboard.evaluation.evaluate import run_episode
from leaderboard.evaluation.records import record_problem
from leaderboard.evaluation.survivors import survivor_series, whole_swarm
from leaderboard.reports.fault_report import fault_table
from leaderboard.storage.store import episode_key
from leaderboard.studies.faults import FAULT_LEVELS, PRESETS, FaultsConfig, fault_plan
from leaderboard.studies.sweeps import SweepConfig, build_plan

REPO = Path(__file__).resolve().parents[2]


def small(**changes: object) -> FaultsConfig:
    return replace(FaultsConfig(scenarios=("tracking",), policies=("apf", "lloyd"), seeds=(0, 1), steps=10), **changes)


# ------------------------------------------------------------------ the plan
def test_level_zero_is_the_plain_grid_key_for_key_and_every_level_has_its_own_key() -> None:
    cfg = small()
    plan = fault_plan(cfg)
    plain = build_plan("run", SweepConfig(scenarios=("tracking",), policies=("apf", "lloyd"), seeds=(0, 1), steps=10))
    keys = [episode_key(s.key_fields()) for s in plan.specs]
    assert keys[: len(plain.specs)] == [episode_key(s.key_fields()) for s in plain.specs]
    above = sum(len(levels) - 1 for levels in FAULT_LEVELS.values())
    assert len(plan.specs) == len(plain.specs) * (1 + above) == 4 * 16
    assert len(set(keys)) == len(keys)
    for spec in plan.specs[len(plain.specs) :]:
        assert len(spec.faults) == 1 and spec.faults[0][1] > 0


def test_a_fault_trained_mappo_row_stands_beside_the_default_one(tmp_path: Path) -> None:
    import shutil

    from leaderboard.methods import method_entry

    shipped = method_entry("mappo").checkpoint_path("tracking", {})
    assert shipped is not None
    shutil.copy(shipped, tmp_path / "tracking.pt")
    assert "left out" in " ".join(fault_plan(small(scenarios=("coverage",), extra_mappo=str(tmp_path))).notes)
    plan = fault_plan(small(policies=("apf",), extra_mappo=str(tmp_path)))
    rows = {(s.policy, s.variant) for s in plan.specs}
    assert rows == {("apf", None), ("mappo", f"checkpoints={tmp_path}")}
    extra = [s for s in plan.specs if s.policy == "mappo"]
    assert dict(extra[0].policy_options)["checkpoint"] == str(tmp_path / "tracking.pt")
    assert len(extra) == 2 * 16 and {s.faults for s in extra} >= {(), (("attrition_rate", 0.3),)}


def test_a_fault_joins_the_variant_of_a_method_with_options_and_comes_off_again() -> None:
    spec = EpisodeSpec("tracking", "mappo", variant="checkpoints=/tmp/c", faults=(("obs_delay", 3),))
    fields = spec.key_fields()
    assert fields["variant"] == "checkpoints=/tmp/c; faults: obs_delay=3"
    assert fields["faults"] == {"obs_delay": 3}
    assert method_variant(fields) == "checkpoints=/tmp/c"
    plain = EpisodeSpec("tracking", "apf", faults=(("link_loss", 0.25),)).key_fields()
    assert plain["variant"] == fault_label({"link_loss": 0.25}) == "faults: link_loss=0.25"
    assert method_variant(plain) is None
    assert "faults" not in EpisodeSpec("tracking", "apf").key_fields()


@pytest.mark.parametrize(
    ("faults", "message"),
    [
        ((("attrition_rate", 1.5),), r"^attrition_rate=1\.5 is invalid: expected a finite number in \[0, 1\]$"),
        ((("stuck_rate", 0.0),), "expected levels above 0"),
        ((("obs_delay", 11),), r"obs_delay=11 is invalid: expected an integer in \[0, max_cycles = 10\]"),
    ],
)
def test_a_bad_fault_of_an_episode_is_refused(faults: tuple, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        EpisodeSpec("coverage", "apf", steps=10, faults=faults).make_env()


def test_the_grid_refuses_levels_without_zero_unknown_faults_and_delays_beyond_the_horizon() -> None:
    with pytest.raises(ValueError, match="levels of link_loss=.* expected levels that include 0"):
        small(levels=(("link_loss", (0.5,)),))
    with pytest.raises(ValueError, match="fault='noise' is invalid"):
        small(levels=(("noise", (0.0, 1.0)),))
    with pytest.raises(ValueError, match="obs_delay=12 is invalid"):
        small(levels=(("obs_delay", (0, 12)),))
    for preset in PRESETS.values():
        assert {f for f, _ in preset.levels} == set(FAULT_LEVELS)
        assert all(len(levels) >= 4 and levels[0] == 0 for _, levels in preset.levels)


# ------------------------------------------------------------------ episodes
def test_an_episode_under_attrition_scores_the_survivors_and_records_the_fraction_lost() -> None:
    spec = EpisodeSpec("coverage", "apf", steps=30, seed=3, faults=(("attrition_rate", 0.5),))
    record = run_episode(spec)
    assert record_problem(record, need_traces=True) is None
    assert 0 < record["lost_fraction"] < 1 and record["wiped_out"] is False
    env = spec.make_env()
    env.reset(seed=3)
    failed_at = env.unwrapped.world.fault_state.failed_at[0]
    assert record["lost_fraction"] == pytest.approx(float((failed_at <= 30).mean()))
    plain = run_episode(replace(spec, faults=()))
    assert "lost_fraction" not in plain and record["initial"] == plain["initial"]


def test_a_swarm_that_fails_entirely_ends_with_a_finite_record() -> None:
    spec = EpisodeSpec("tracking", "apf", n_agents=3, steps=40, seed=1, faults=(("attrition_rate", 1.0),))
    record = run_episode(spec)
    assert record["wiped_out"] is True and record["lost_fraction"] == 1.0
    assert record_problem(record, need_traces=True) is None
    assert len(record["traces"]["task"]) == 41


def test_survivor_series_holds_the_last_value_once_nobody_is_left() -> None:
    from spin_envs import default_config

    pos = np.random.default_rng(0).uniform(10, 90, size=(4, 3, 2))
    tgt = np.full((4, 1, 2), 50.0)
    alive = np.array([[1, 1, 1], [1, 0, 1], [0, 0, 0], [0, 0, 0]], bool)
    series = survivor_series("tracking", pos, tgt, alive, default_config("tracking"))
    np.testing.assert_allclose(series[1], np.linalg.norm(pos[1][[0, 2]] - 50.0, axis=1).mean())
    assert series[2] == series[3] == series[1]
    obs = whole_swarm({"a": np.ones(3, np.float32)}, ["a", "b"], 3)
    assert obs["a"].tolist() == [1, 1, 1] and obs["b"].tolist() == [0, 0, 0]


# ------------------------------------------------------------------ table
def _record(fault: dict, level_seed: int, final: float, policy: str = "apf", lost: float | None = None) -> dict:
    spec = EpisodeSpec("tracking", policy, seed=level_seed, faults=tuple(fault.items()))
    out = {**spec.key_fields(), "final": final, "overlap_events": 0, "overlap_fraction": 0.0}
    out |= {"min_separation": 4.0, "wall_contacts": 0}
    return out | ({"lost_fraction": lost} if lost is not None else {})


def test_the_table_puts_the_plain_episodes_at_level_zero_of_every_fault() -> None:
    records = [_record({}, s, 1.0 + s) for s in range(4)]
    records += [_record({"attrition_rate": 0.3}, s, 5.0 + s, lost=0.2 + 0.1 * s) for s in range(4)]
    records += [_record({"link_loss": 0.5}, s, 2.0) for s in range(4)]
    md, rows, columns = fault_table(records)
    assert [(r["fault"], r["level"]) for r in rows] == [
        ("attrition_rate", 0.0),
        ("attrition_rate", 0.3),
        ("link_loss", 0.0),
        ("link_loss", 0.5),
    ]
    assert {r["method"] for r in rows} == {"APF"}
    assert rows[0]["iqm"] == rows[2]["iqm"] == pytest.approx(2.5)  # the plain records, twice
    assert rows[1]["lost_fraction"] == pytest.approx(0.35) and rows[0]["lost_fraction"] == 0.0
    assert rows[3]["lost_fraction"] is None
    assert rows[1]["iqm_ci_low"] <= rows[1]["iqm"] <= rows[1]["iqm_ci_high"]
    assert {"Fault", "Level", "Method", "Final IQM [95% CI]", "Lost"} <= set(columns)


# ------------------------------------------------------------------ the command
@pytest.mark.slow
def test_the_command_writes_its_table_and_figure_and_a_rerun_reuses_every_record(tmp_path: Path) -> None:
    command = [
        sys.executable,
        "-m",
        "leaderboard",
        "faults",
        "--scenarios",
        "tracking",
        "--policies",
        "apf",
        "--policy",
        "tests.leaderboard.thirdparty_policy:make_policy",
        "--seeds",
        "2",
        "--steps",
        "8",
        "--faults",
        "attrition_rate",
        "link_loss",
        "--link-loss",
        "0.5",
        "--out",
        str(tmp_path),
        "--workers",
        "2",
        "--no-progress",
    ]
    run = dict(capture_output=True, text=True, cwd=REPO, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    done = subprocess.run(command, **run)  # type: ignore[call-overload]
    assert done.returncode == 0, done.stderr
    with (tmp_path / "table.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {"fault", "level", "method", "iqm", "iqm_ci_low", "iqm_ci_high", "lost_fraction"} <= set(rows[0])
    assert {(r["fault"], r["level"]) for r in rows} == {
        ("attrition_rate", "0.0"),
        ("attrition_rate", "0.1"),
        ("attrition_rate", "0.3"),
        ("attrition_rate", "0.5"),
        ("link_loss", "0.0"),
        ("link_loss", "0.5"),
    }
    assert {r["method"] for r in rows} == {"APF", "tests.leaderboard.thirdparty_policy:make_policy"}
    assert (tmp_path / "degradation.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "study.json").read_text())["study"] == "faults"
    episodes = len((tmp_path / "results.jsonl").read_text().splitlines())
    assert episodes == 2 * 2 * (1 + 3 + 1)
    again = subprocess.run(command, **run)  # type: ignore[call-overload]
    assert again.returncode == 0 and f"{episodes} episodes ({episodes} from an earlier run" in again.stdout
    from leaderboard.reports.site import build_site

    page = build_site([tmp_path], tmp_path / "site").read_text()
    assert "Faults: attrition" in page and '<table data-scenario="tracking">' in page and "degradation.png" in page
