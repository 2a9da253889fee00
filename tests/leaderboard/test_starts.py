"""Recorded starts: the paper's set, its replay through the evaluator, bad files, the CLI's --starts."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import spin_envs
from leaderboard.cli import main
from leaderboard.evaluation.evaluate import EpisodeSpec, rollout, run_episode
from leaderboard.evaluation.starts import PAPER, RecordedStart, StartSet, compare_with_recorded, load_starts
from leaderboard.sandbox.factories import build_policy
from leaderboard.storage.store import ResultStore, episode_key
from leaderboard.studies.sweeps import SweepConfig, build_plan

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden_prototype_n10.npz"
SCENARIOS = ("tracking", "coverage", "multi_goal")
#: The paper's Table 1 "Init." column and the prototype's final means over the five starts.
PAPER_INITIAL = {"tracking": 38.648, "coverage": 0.500, "multi_goal": 26.209}
PROTOTYPE_FINAL = {
    ("tracking", "spin"): 12.079, ("tracking", "apf"): 4.621, ("tracking", "cbba"): 12.789,
    ("coverage", "spin"): 0.452, ("coverage", "apf"): 0.452, ("coverage", "cbba"): 0.494,
    ("multi_goal", "spin"): 6.756, ("multi_goal", "apf"): 6.838, ("multi_goal", "cbba"): 8.133,
}  # fmt: skip
#: The recorded states carry this much rounding (tests/envs/test_golden.py::SEQUENTIAL_EXACT).
RECORDED_ROUNDING = 1e-5
#: Closed loop over the first steps: float32 observations move the actions by up to 3.5e-4
#: (the reference README); measured worst position deviation after 6 steps 7.2e-6.
FIRST_STEPS, CLOSED_LOOP = 6, 1e-4


@pytest.fixture(scope="module")
def paper() -> StartSet:
    return load_starts(PAPER)


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(GOLDEN) as data:
        return {k: data[k] for k in data.files}


def test_the_paper_set_holds_the_starts_of_table_1(paper: StartSet) -> None:
    assert (paper.label, paper.n_agents, paper.steps) == ("paper", 10, 120)
    assert paper.scenarios() == list(SCENARIOS)
    for index, scenario in enumerate(SCENARIOS):
        assert paper.trials(scenario) == [0, 1, 2, 3, 4]
        for k in range(5):
            start = paper.get(scenario, k)
            assert start.seed == 7 + 1000 * k + 101 * index  # the prototype's seeding
            assert [p for p, _ in start.finals] == ["apf", "cbba", "spin"]
            assert not start.velocities.any()
        means = {p: np.mean([paper.get(scenario, k).final(p) for k in range(5)]) for p in ("spin", "apf", "cbba")}
        for policy, mean in means.items():
            assert mean == pytest.approx(PROTOTYPE_FINAL[(scenario, policy)], abs=5e-4)
    with pytest.raises(ValueError, match="no tracking trial 5: it holds tracking trials 0…4"):
        paper.get("tracking", 5)


def test_replaying_a_start_reproduces_its_initial_metric_exactly(paper: StartSet) -> None:
    for scenario in SCENARIOS:
        initial = []
        for k in paper.trials(scenario):
            start = paper.get(scenario, k)
            record = run_episode(EpisodeSpec(scenario, "apf", 10, k, 1, start=start))
            # Exact up to the last bit of float64 summation (Coverage's entropy of 0.5 is 0.4999999999999999).
            assert record["initial"] == pytest.approx(start.initial, abs=1e-12, rel=0)
            assert record["starts"] == "paper" and record["start"] == {"trial": k, "seed": start.seed}
            np.testing.assert_array_equal(record["traces"]["final_targets"], start.target_path[1])
            initial.append(record["initial"])
        assert np.mean(initial) == pytest.approx(PAPER_INITIAL[scenario], abs=1e-3)


def test_the_paper_starts_are_the_golden_traces_and_the_env_replays_their_first_steps(
    paper: StartSet, golden: dict[str, np.ndarray]
) -> None:
    for scenario in SCENARIOS:
        for policy in ("spin", "apf", "cbba"):
            for k in range(3):
                name, start = f"{scenario}_{policy}_trial{k}", paper.get(scenario, k)
                pos, vel, act = golden[name + "_positions"], golden[name + "_velocities"], golden[name + "_actions"]
                np.testing.assert_array_equal(start.positions, pos[0])
                np.testing.assert_allclose(start.target_path, golden[name + "_targets"], atol=RECORDED_ROUNDING)
                env = spin_envs.make(scenario, n_agents=10, max_cycles=120)
                env.reset(seed=k, options=start.reset_options(120))
                for t in range(FIRST_STEPS):
                    np.testing.assert_allclose(env.unwrapped.targets, golden[name + "_targets"][t], atol=1e-9)
                    env.step({f"agent_{i}": act[t, i] for i in range(10)})  # open loop: the recorded actions
                    np.testing.assert_allclose(env.unwrapped.positions, pos[t + 1], atol=RECORDED_ROUNDING)
                    np.testing.assert_allclose(env.unwrapped.velocities, vel[t + 1], atol=RECORDED_ROUNDING)


@pytest.mark.parametrize("policy", ["spin", "apf", "cbba"])
def test_the_evaluator_follows_the_golden_traces_in_closed_loop(
    policy: str, paper: StartSet, golden: dict[str, np.ndarray]
) -> None:
    for scenario in SCENARIOS:
        start = paper.get(scenario, 0)
        env = EpisodeSpec(scenario, policy, 10, 0, FIRST_STEPS, start=start).make_env()
        run = rollout(env, build_policy(policy, env), 0, FIRST_STEPS, policy, start.reset_options(FIRST_STEPS))
        recorded = golden[f"{scenario}_{policy}_trial0_positions"][: FIRST_STEPS + 1]
        np.testing.assert_allclose(run.positions, recorded, atol=CLOSED_LOOP)


def test_a_spec_refuses_a_start_it_cannot_replay(paper: StartSet) -> None:
    start = paper.get("tracking", 2)
    with pytest.raises(ValueError, match="cannot serve scenario='coverage', seed=2"):
        EpisodeSpec("coverage", "apf", 10, 2, 120, start=start)
    with pytest.raises(ValueError, match="cannot serve scenario='tracking', seed=0"):
        EpisodeSpec("tracking", "apf", 10, 0, 120, start=start)
    with pytest.raises(ValueError, match="n_agents=25 is invalid .*expected 10"):
        EpisodeSpec("tracking", "apf", 25, 2, 120, start=start)
    with pytest.raises(ValueError, match="steps=121 is invalid .*expected 1 … 120"):
        EpisodeSpec("tracking", "apf", 10, 2, 121, start=start)
    replayed = EpisodeSpec("tracking", "apf", 10, 2, 120, start=start)
    assert episode_key(replayed.key_fields()) != episode_key(EpisodeSpec("tracking", "apf", 10, 2, 120).key_fields())


def test_a_plan_on_recorded_starts_checks_the_grid(paper: StartSet) -> None:
    plan = build_plan("run", SweepConfig(policies=("apf",), policies_explicit=True, starts=paper))
    assert len(plan.specs) == 15
    assert all(s.start == paper.get(s.scenario, s.seed) for s in plan.specs)
    for bad, message in [
        ({"n_agents": (25,)}, "--n 25 is invalid with --starts paper: its starts have N = 10"),
        ({"steps": 200}, "--steps 200 is invalid with --starts paper: expected 1 … 120"),
        ({"seeds": (4, 5)}, "seeds \\[5\\] are invalid with --starts paper: .*trials 0 … 4"),
    ]:
        with pytest.raises(ValueError, match=message):
            build_plan("run", SweepConfig(policies=("apf",), starts=paper, **bad))  # type: ignore[arg-type]
    one = StartSet("one", tuple(s for s in paper.starts if s.scenario == "coverage"))
    with pytest.raises(ValueError, match="no starts for scenario\\(s\\) \\['tracking'\\]: it holds \\['coverage'\\]"):
        build_plan("run", SweepConfig(scenarios=("tracking", "coverage"), policies=("apf",), starts=one))


# ----------------------------------------------------------------------------- files


def _write(path: Path, starts: StartSet, steps: int, **changes: np.ndarray | None) -> Path:
    """A start file in the layout of leaderboard.evaluation.starts from ``starts``, its paths cut to ``steps``."""
    arrays: dict[str, Any] = {}
    for s in starts.starts:
        prefix = f"{s.scenario}_trial{s.trial}_"
        arrays[prefix + "positions0"] = s.positions
        arrays[prefix + "targets"] = s.target_path[: steps + 1]
        arrays[prefix + "seed"] = np.int64(s.seed or 0)
        if s.initial is not None:
            arrays[prefix + "initial"] = np.float64(s.initial)
        for policy, final in s.finals:
            arrays[f"{prefix}{policy}_final"] = np.float64(final)
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = value
    np.savez(path, **arrays)
    return path


def _two_coverage_starts(paper: StartSet) -> StartSet:
    return StartSet("x", tuple(s for s in paper.starts if s.scenario == "coverage" and s.trial < 2))


def test_a_written_file_reads_back(tmp_path: Path, paper: StartSet) -> None:
    path = _write(tmp_path / "mine.npz", _two_coverage_starts(paper), 4)
    mine = load_starts(path)
    assert mine.label.startswith("mine.npz@") and len(mine.label) == len("mine.npz@") + 12
    assert (mine.scenarios(), mine.trials("coverage"), mine.steps) == (["coverage"], [0, 1], 4)
    start = mine.get("coverage", 1)
    assert isinstance(start, RecordedStart) and start.seed == 1108
    np.testing.assert_array_equal(start.positions, paper.get("coverage", 1).positions)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"coverage_trial1_targets": None}, "key 'coverage_trial1_targets' is missing"),
        ({"coverage_trial0_positions0": np.zeros((10, 3))}, "key 'coverage_trial0_positions0' has shape \\(10, 3\\)"),
        ({"coverage_trial0_targets": np.zeros((5, 2))}, "key 'coverage_trial0_targets' has shape \\(5, 2\\)"),
        (
            {"coverage_trial0_targets": np.full((5, 4, 2), 50.0)},
            "key 'coverage_trial0_targets' has shape \\(5, 4, 2\\)",
        ),
        ({"coverage_trial0_positions0": np.full((10, 2), np.nan)}, "key 'coverage_trial0_positions0' holds NaN"),
        ({"coverage_trial0_positions0": np.full((10, 2), 50.0)}, "key 'coverage_trial0_positions0' has overlapping"),
        ({"coverage_trial0_seed": np.float64(1.5)}, "key 'coverage_trial0_seed' .*expected an integer"),
        ({"coverage_trial0_apf_final": np.zeros(2)}, "key 'coverage_trial0_apf_final' .*expected a finite number"),
        ({"coverage_trial0_postions0": np.zeros((10, 2))}, "key 'coverage_trial0_postions0' is not of the form"),
        ({"swarming_trial0_positions0": np.zeros((10, 2))}, "key 'swarming_trial0_positions0': unknown scenario"),
        ({"coverage_trial3_positions0": np.zeros((10, 2))}, "coverage has trials \\[0, 1, 3\\]: expected 0 … K − 1"),
        ({"coverage_trial1_targets": np.full((8, 9, 2), 50.0)}, "coverage_trial1 has N = 10, T = 7, but"),
    ],
)
def test_a_bad_file_names_the_key_at_fault(tmp_path: Path, paper: StartSet, changes: dict, message: str) -> None:
    path = _write(tmp_path / "bad.npz", _two_coverage_starts(paper), 4, **changes)
    with pytest.raises(ValueError, match=message):
        load_starts(path)


def test_what_is_not_a_start_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "notes.npz").write_text("positions")
    with pytest.raises(ValueError, match="file '.*notes.npz': cannot read it as an .npz archive"):
        load_starts(tmp_path / "notes.npz")
    with pytest.raises(ValueError, match="file 'missing.npz': no such file"):
        load_starts("missing.npz")
    with pytest.raises(ValueError, match="is a folder: expected 'paper' or an .npz file"):
        load_starts(tmp_path)
    np.savez(tmp_path / "empty.npz")
    with pytest.raises(ValueError, match="holds no arrays"):
        load_starts(tmp_path / "empty.npz")


def test_the_cli_reports_a_bad_starts_file(tmp_path: Path, paper: StartSet, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _write(tmp_path / "bad.npz", _two_coverage_starts(paper), 4, coverage_trial1_targets=None)
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--starts", str(bad), "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    assert "argument --starts: file" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_tiny_cli_run_on_recorded_starts(tmp_path: Path, paper: StartSet, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "mine.npz", _two_coverage_starts(paper), 3)
    out = tmp_path / "out"
    argv = ["run", "--starts", str(path), "--policies", "apf", "--workers", "1", "--no-progress", "--no-figures"]
    assert main([*argv, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    records = ResultStore(out / "results.jsonl").load()
    label = load_starts(path).label
    assert [(r["scenario"], r["seed"], r["steps"], r["starts"]) for r in records] == [
        ("coverage", 0, 3, label),
        ("coverage", 1, 3, label),
    ]
    assert f"Starts: the recorded set {label!r}" in printed
    assert "| starts |" in (out / "table.md").read_text()
    rows = [dict(zip(["Trial", "Init.", "Init. recorded"], r, strict=True)) for r in _comparison(out)]
    assert [r["Trial"] for r in rows] == ["0", "1", "mean"]
    assert all(float(r["Init."]) == pytest.approx(float(r["Init. recorded"]), abs=1e-12) for r in rows)
    # A rerun resumes from the replayed records; a seeded run in the same folder does not take them.
    assert main([*argv, "--out", str(out)]) == 0
    assert "2 episodes (2 from an earlier run" in capsys.readouterr().out
    seeded = ["run", "--scenarios", "coverage", "--policies", "apf", "--seeds", "2", "--steps", "3", *argv[5:]]
    assert main([*seeded, "--out", str(out)]) == 0
    assert "2 episodes (0 from an earlier run" in capsys.readouterr().out
    assert len(ResultStore(out / "results.jsonl").load()) == 4


def _comparison(out: Path) -> list[tuple[str, str, str]]:
    lines = (out / "starts_comparison.csv").read_text().splitlines()
    header = lines[0].split(",")
    cols = [header.index(c) for c in ("Trial", "Init.", "Init. recorded")]
    return [tuple(line.split(",")[c] for c in cols) for line in lines[1:]]  # type: ignore[misc]


def test_the_comparison_takes_only_the_recorders_configuration(paper: StartSet) -> None:
    start = paper.get("tracking", 0)
    base = {"scenario": "tracking", "policy": "apf", "n_agents": 10, "seed": 0, "steps": 120, "starts": "paper"}
    record = {**base, "initial": start.initial, "final": 4.6}
    noisy = {**record, "noise_sigma": 0.5, "final": 9.0}
    seeded = {**record, "starts": None, "final": 9.0}
    rows = compare_with_recorded([record, noisy, seeded], paper)
    assert [(r["Scenario"], r["Method"], r["Trial"]) for r in rows] == [
        ("Tracking", "APF", 0),
        ("Tracking", "APF", "mean"),
    ]
    assert rows[0]["Δ final"] == pytest.approx(4.6 - float(start.final("apf") or 0.0))
    assert rows[1]["max |Δ|"] == pytest.approx(abs(rows[0]["Δ final"]))
    assert json.dumps(rows)  # plain numbers and strings
