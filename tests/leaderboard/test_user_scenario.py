"""A scenario written in one file outside the package goes through ``spin-leaderboard run``.

The file is ``tests/envs/user_scenario.py`` (``user/Ring-v0``: goals on a turning circle,
``target_kind = "goal"``); the CLI imports it from the current directory by the Gymnasium
convention ``module:id``. The generic policies serve it, SPIN (whose gains are the paper's,
per scenario) is left out with its reason, and the tables label it from its metric.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from leaderboard.cli import main
from leaderboard.evaluation.scenarios import resolve, stress_columns
from leaderboard.studies.sweeps import SweepConfig, build_plan

USER_DIR = Path(__file__).resolve().parents[1] / "envs"
RING = "user_scenario:user/Ring-v0"


@pytest.fixture()
def in_user_dir(monkeypatch: pytest.MonkeyPatch) -> None:
    """Work from the folder of the user's file, as a user would (the CLI puts it on sys.path)."""
    monkeypatch.chdir(USER_DIR)
    monkeypatch.syspath_prepend(str(USER_DIR))


@pytest.mark.slow
@pytest.mark.usefixtures("in_user_dir")
def test_spin_leaderboard_runs_a_scenario_from_a_file_of_its_own(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ring"
    argv = ["run", "--scenarios", RING, "--policies", "random", "apf", "cbba", "lloyd"]
    argv += ["--seeds", "2", "--steps", "12", "--workers", "1", "--out", str(out), "--no-progress", "--no-figures"]
    assert main(argv) == 0
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert sorted({r["policy"] for r in records}) == ["apf", "cbba", "lloyd", "random"]
    assert {r["scenario"] for r in records} == {"ring"} and len(records) == 8
    for r in records:
        assert r["steps"] == 12 and len(r["traces"]["task"]) == 13
        assert sum(r["goal_balance"]) == 10  # its targets are goals: agents per goal are recorded
        assert r["improvement"] == pytest.approx(r["initial"] - r["final"])  # its metric is "min"
    by_policy = {r["policy"]: r for r in records if r["seed"] == 0}
    assert by_policy["apf"]["final"] < by_policy["random"]["final"]  # APF heads for the goals
    table = (out / "table.md").read_text()
    assert table.count("| Ring |") == 4  # the scenario's label, one row per policy
    capsys.readouterr()


@pytest.mark.usefixtures("in_user_dir")
def test_paper_policies_without_constants_for_it_are_left_out_with_the_reason() -> None:
    ring = resolve(RING)
    assert ring.name == "ring" and ring.target_kind == "goal"
    plan = build_plan("run", SweepConfig(scenarios=("ring",), policies=("spin", "apf"), seeds=(0,)))
    assert [s.policy for s in plan.specs] == ["apf"]
    assert any("SPIN has no gains for scenario 'ring'" in note for note in plan.notes)
    # Table 2 columns from its metric: the label as the header, no P90/MAD (not declared a mean of distances).
    assert [c.header for c in stress_columns("ring")] == ["Ring"]


@pytest.mark.usefixtures("in_user_dir")
def test_unknown_scenarios_and_modules_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="unknown scenario 'user/Nope-v0': expected one of .*'tracking'"):
        resolve("user_scenario:user/Nope-v0")
    with pytest.raises(ValueError, match="cannot import module 'no_such_scenario_module'"):
        resolve("no_such_scenario_module:user/Ring-v0")
