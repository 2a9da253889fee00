"""``spin-leaderboard budget``: snapshots from folders and factories, the plan, the table, the CLI end to end."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from leaderboard.cli import main
from leaderboard.studies import budget
from leaderboard.studies.sweeps import SweepConfig, build_plan
from mappo_training.checkpoint import load_checkpoint, save_checkpoint

SHIPPED = Path(__file__).resolve().parents[2] / "mappo_training" / "checkpoints"
FACTORY = "tests.leaderboard.thirdparty_policy:make_policy"


def _snapshots(folder: Path, scenario: str, frames: tuple[int, ...]) -> Path:
    """A run folder whose ``snapshots/`` holds the shipped actor at each of ``frames``, weights scaled apart."""
    payload = load_checkpoint(SHIPPED / f"{scenario}.pt")
    for i, f in enumerate(frames):
        actor = {k: v * (1.0 - 0.3 * i / len(frames)) for k, v in payload["actor"].items()}
        save_checkpoint({**payload, "actor": actor, "frames": f}, folder / "snapshots" / f"frames_{f:09d}.pt")
    (folder / "checkpoint.pt").write_bytes(b"the training state, not a snapshot")
    return folder


def _record(scenario: str, seed: int, final: float, variant: str | None = None, policy: str = "mappo") -> dict:
    return {"scenario": scenario, "policy": policy, "seed": seed, "final": final, "variant": variant, "coupling": None}


def test_snapshot_variant_round_trips_and_bad_entries_are_named() -> None:
    snap = budget.Snapshot("MAPPO", 96_000, "mappo", "runs/t/snapshots/frames_000096000.pt")
    assert budget.parse_variant(snap.variant) == ("MAPPO", 96_000)
    assert budget.parse_variant(None) is None and budget.parse_variant("mapper=trained") is None
    third = budget.parse_snapshot("4800=my_pkg.policies:make", "mine")
    assert (third.policy, third.frames, third.checkpoint, third.scenario) == ("my_pkg.policies:make", 4800, None, None)
    assert budget.parse_variant(third.variant) == ("mine", 4800)
    with pytest.raises(ValueError, match=r"--snapshot 'my_pkg:make' is invalid: expected FRAMES=module:factory"):
        budget.parse_snapshot("my_pkg:make", "x")
    with pytest.raises(ValueError, match=r"label='a=b' is invalid"):
        budget.Snapshot("a=b", 1, "mappo", "x.pt")
    with pytest.raises(ValueError, match=r"frames=-1 is invalid: expected an integer >= 0"):
        budget.Snapshot("MAPPO", -1, "mappo", "x.pt")
    with pytest.raises(ValueError, match="a MAPPO snapshot needs its checkpoint file"):
        budget.Snapshot("MAPPO", 1, "mappo")


def test_folder_snapshots_are_read_from_their_checkpoints(tmp_path: Path) -> None:
    run = _snapshots(tmp_path / "run", "coverage", (2400, 4800))
    snaps = budget.snapshots_from_folder(run)
    assert [(s.scenario, s.frames, s.n_agents, Path(s.checkpoint or "").name) for s in snaps] == [
        ("coverage", 2400, 10, "frames_000002400.pt"),
        ("coverage", 4800, 10, "frames_000004800.pt"),
    ]  # the training state checkpoint.pt is not among them
    assert budget.snapshots_from_folder(run / "snapshots") == snaps  # the snapshots folder itself works too
    with pytest.raises(ValueError, match=r"--runs .* is invalid: it holds no snapshot"):
        budget.snapshots_from_folder(tmp_path / "empty")
    (run / "snapshots" / "frames_000009999.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=r"corrupt or truncated"):
        budget.snapshots_from_folder(run)


def test_plan_scores_each_snapshot_on_its_scenario_and_references_as_the_run_study(tmp_path: Path) -> None:
    snaps = budget.snapshots_from_folder(_snapshots(tmp_path / "run", "tracking", (100, 200)))
    third = budget.parse_snapshot(f"50={FACTORY}", "greedy")
    cfg = budget.BudgetConfig(
        snapshots=(*snaps, third), scenarios=("tracking", "multi_goal"), references=("spin", "apf"), seeds=(0, 1)
    )
    specs = budget.budget_plan(cfg)
    mappo = [s for s in specs if s.policy == "mappo"]
    assert {(s.scenario, budget.parse_variant(s.variant)) for s in mappo} == {
        ("tracking", ("MAPPO", 100)),
        ("tracking", ("MAPPO", 200)),
    }  # a checkpoint runs only on the scenario it was trained on
    for spec in mappo:
        point = budget.parse_variant(spec.variant)
        assert point is not None and dict(spec.policy_options)["checkpoint"].endswith(f"frames_{point[1]:09d}.pt")
    assert {s.scenario for s in specs if s.policy == FACTORY} == {"tracking", "multi_goal"}
    refs = [s for s in specs if s.variant is None]
    run = SweepConfig(
        scenarios=("tracking", "multi_goal"), policies=("spin", "apf"), policies_explicit=True, seeds=(0, 1)
    )
    assert refs == build_plan("run", run).specs  # the same episodes, so their records are the run study's
    assert len(specs) == 2 * 2 + 2 * 2 + 2 * 2 * 2
    with pytest.raises(ValueError, match=r"n_agents=25 is invalid for snapshot .*trained at N = 10 \(pass --n 10\)"):
        budget.BudgetConfig(snapshots=tuple(snaps), n_agents=25)
    with pytest.raises(ValueError, match=r"the snapshots are for \['tracking'\]"):
        budget.BudgetConfig(snapshots=tuple(snaps), scenarios=("coverage",))


def test_table_orders_frames_and_judges_references_by_disjoint_intervals() -> None:
    late = budget.Snapshot("MAPPO", 2000, "mappo", "b.pt").variant
    early = budget.Snapshot("MAPPO", 1000, "mappo", "a.pt").variant
    records = [_record("tracking", s, 30.0 + s, early) for s in range(5)]
    records += [_record("tracking", s, 5.0 + 0.1 * s, late) for s in range(5)]
    records += [_record("tracking", s, 10.0 + 0.1 * s, policy="lloyd") for s in range(5)]
    records += [_record("tracking", s, f, policy="apf") for s, f in enumerate((1, 3, 20, 36, 40))]  # overlaps both
    md, rows, columns = budget.budget_table(records)
    assert columns[:4] == ["Scenario", "Method", "Frames", "Seeds"]
    assert [(r["Method"], r["Frames"]) for r in rows] == [
        ("MAPPO", 1000),
        ("MAPPO", 2000),
        ("Lloyd", None),
        ("APF", None),
    ]
    # Distances improve downwards: 30+ is worse than Lloyd's 10, 5 better; APF's spread overlaps both.
    assert (rows[0]["better_than"], rows[0]["worse_than"]) == ("", "Lloyd")
    assert (rows[1]["better_than"], rows[1]["worse_than"]) == ("Lloyd", "")
    assert all(r["iqm_ci_low"] <= r["iqm"] <= r["iqm_ci_high"] for r in rows)
    assert md[1]["Final IQM [95% CI]"].startswith("5.200 [")
    # Entropy improves upwards: the same numbers flip the verdicts.
    flipped = [{**r, "scenario": "coverage"} for r in records]
    rows = budget.budget_table(flipped)[1]
    assert (rows[0]["better_than"], rows[1]["worse_than"]) == ("Lloyd", "Lloyd")


@pytest.mark.slow
def test_cli_budget_end_to_end_and_resumes(tmp_path: Path) -> None:
    run = _snapshots(tmp_path / "run", "tracking", (960, 1920))
    out = tmp_path / "budget"
    argv = ["budget", "--runs", str(run), "--seeds", "2", "--steps", "8", "--references", "apf", "lloyd"]
    argv += ["--out", str(out), "--no-progress"]
    assert main(argv) == 0
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert [(r["Method"], r["Frames"], r["Seeds"]) for r in rows] == [
        ("MAPPO", "960", "2"),
        ("MAPPO", "1920", "2"),
        ("APF", "", "2"),
        ("Lloyd", "", "2"),
    ]
    assert (out / "budget.png").stat().st_size > 5000
    assert json.loads((out / "study.json").read_text())["study"] == "budget"
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert len(records) == 8 and all(
        r["fingerprint"].count("checkpoint sha256:") for r in records if r["policy"] == "mappo"
    )
    # The two snapshots' weights differ, so their episodes do.
    finals = {r["variant"]: r["final"] for r in records if r["policy"] == "mappo" and r["seed"] == 0}
    assert len(set(finals.values())) == 2
    assert main(argv) == 0  # a rerun reuses every episode
    assert len((out / "results.jsonl").read_text().splitlines()) == 8


@pytest.mark.slow
def test_cli_budget_takes_factory_snapshots_and_names_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "third"
    argv = ["budget", "--snapshot", f"100={FACTORY}", "--snapshot", f"200={FACTORY}", "--label", "greedy"]
    argv += ["--scenarios", "multi_goal", "--seeds", "1", "--steps", "5", "--references", "apf"]
    assert main([*argv, "--out", str(out), "--no-progress", "--no-figures"]) == 0
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert [(r["Method"], r["Frames"]) for r in rows] == [("greedy", "100"), ("greedy", "200"), ("APF", "")]
    assert not (out / "budget.png").exists()
    capsys.readouterr()
    assert main(["budget", "--out", str(tmp_path / "none")]) == 2
    assert "no snapshots: give --runs DIR" in capsys.readouterr().err
    assert main(["budget", "--snapshot", "x=y:z", "--out", str(tmp_path / "bad")]) == 2
    assert "--snapshot 'x=y:z' is invalid" in capsys.readouterr().err
