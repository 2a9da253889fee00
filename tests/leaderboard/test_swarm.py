"""Arena densities, the arena in the episode key, and ``scaling --preset swarm`` at small N."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from leaderboard.cli import build_parser, main
from leaderboard.evaluation.arena import arena_size_for, check_fits, paper_arena_size
from leaderboard.evaluation.evaluate import EpisodeSpec, run_episode
from leaderboard.execution.parallel import run_sweep, spec_key
from leaderboard.storage.store import ResultStore, episode_key
from leaderboard.studies import swarm
from leaderboard.studies.swarm_probe import Cell, Limits, Probes
from leaderboard.studies.sweeps import DEFAULTS, build_plan

REPO = Path(__file__).resolve().parents[2]
HELPERS = "tests.leaderboard.swarm_policies"


# ----------------------------------------------------------------------------- the density formula


def test_paper_density_grows_the_arena_as_the_square_root_of_n() -> None:
    assert paper_arena_size(10) == 100.0
    assert paper_arena_size(1_000) == pytest.approx(1_000.0)
    assert paper_arena_size(10_000) == pytest.approx(100 * math.sqrt(1_000))
    for n in (1, 25, 400):  # the same agents per unit² at every N
        assert n / paper_arena_size(n) ** 2 == pytest.approx(10 / 100.0**2)


def test_arena_size_for_each_density() -> None:
    assert arena_size_for("tracking", 400, "fixed") == 100.0
    assert arena_size_for("coverage", 400, "paper") == pytest.approx(632.4555, rel=1e-6)
    assert arena_size_for("multi_goal", 400, "paper", arena_size=250.0) == 250.0  # an explicit side wins
    with pytest.raises(ValueError, match=r"density='dense' is invalid: expected one of \['paper', 'fixed'\]"):
        arena_size_for("tracking", 10, "dense")
    with pytest.raises(ValueError, match=r"arena_size=-1.0 is invalid: expected a finite number > 0"):
        arena_size_for("tracking", 10, "fixed", -1.0)
    with pytest.raises(ValueError, match=r"n_agents=0 is invalid"):
        paper_arena_size(0)


def test_a_swarm_that_does_not_fit_names_the_flag_and_the_way_out() -> None:
    with pytest.raises(ValueError) as err:
        check_fits("tracking", 1_000, 100.0, "--density fixed")
    text = str(err.value)
    assert text.startswith("--density fixed is invalid for --n 1000 in tracking")
    assert "at most 293 agents" in text and "--density paper (side 1000.0)" in text and "--arena-size 182" in text
    check_fits("tracking", 1_000, 182.0, "--arena-size 182")  # the suggested side is enough


# ----------------------------------------------------------------------------- the flags


@pytest.mark.parametrize(
    "study", ["run", "stress", "robustness", "scaling", "diagnostics", "ablation", "latency", "verify"]
)
def test_every_env_subcommand_takes_density_and_arena_size(study: str) -> None:
    parser = build_parser()
    extra = ["--policy", "apf"] if study == "verify" else []
    args = parser.parse_args([study, "--density", "paper", *extra])
    assert args.density == "paper" and args.arena_size is None
    args = parser.parse_args([study, "--arena-size", "250", *extra])
    assert args.arena_size == 250.0 and args.density is None


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--density", "paper", "--arena-size", "200"], "not allowed with argument"),
        (["--density", "sparse"], "invalid choice: 'sparse'"),
        (["--arena-size", "0"], "expected a finite number > 0, got '0'"),
        (["--arena-size", "inf"], "expected a finite number > 0, got 'inf'"),
    ],
)
def test_bad_arena_flags_are_usage_errors(flags: list[str], message: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["stress", *flags])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_a_swarm_beyond_the_fixed_arena_is_refused_before_anything_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    code = main(["scaling", "--n", "1000", "--policies", "apf", "--out", str(tmp_path), "--no-progress"])
    assert code == 2
    assert "--density fixed is invalid for --n 1000" in capsys.readouterr().err
    assert not (tmp_path / "table.md").exists()


def test_density_reaches_every_spec_and_stress_defaults_to_the_fixed_arena() -> None:
    assert DEFAULTS["stress"].density == "fixed"
    fixed = build_plan("stress", DEFAULTS["stress"])
    assert {s.arena() for s in fixed.specs} == {100.0}
    paper = build_plan("stress", DEFAULTS["stress"].__class__(**{**DEFAULTS["stress"].__dict__, "density": "paper"}))
    assert {(s.n_agents, round(s.arena(), 3)) for s in paper.specs} == {
        (25, 158.114), (50, 223.607), (75, 273.861), (100, 316.228)
    }  # fmt: skip


# ----------------------------------------------------------------------------- the key


def test_the_arena_is_part_of_the_episode_key() -> None:
    fixed = EpisodeSpec("tracking", "apf", 25, 0, 5)
    paper = EpisodeSpec("tracking", "apf", 25, 0, 5, arena_size=paper_arena_size(25))
    assert fixed.key_fields()["arena_size"] == 100.0
    assert spec_key(fixed) != spec_key(paper)
    # At the paper's own N the two densities are the same episode.
    assert spec_key(EpisodeSpec("tracking", "apf", 10)) == spec_key(EpisodeSpec("tracking", "apf", 10, arena_size=100))
    record = run_episode(paper)
    assert record["arena_size"] == paper.arena() and episode_key(record) == spec_key(paper)
    assert record["timing"]["controller_step_cpu_s"] >= 0 and record["timing"]["loop_cpu_s"] >= 0


def test_a_rerun_at_another_density_never_reuses_records(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "results.jsonl")
    fixed = [EpisodeSpec("coverage", "apf", 30, seed, 4) for seed in (0, 1)]
    paper = [EpisodeSpec("coverage", "apf", 30, seed, 4, arena_size=paper_arena_size(30)) for seed in (0, 1)]
    assert run_sweep(fixed, store, progress=False).reused == 0
    again = run_sweep(paper, store, progress=False)
    assert again.reused == 0 and {r["arena_size"] for r in again.records} == {paper[0].arena()}
    assert run_sweep(paper, store, progress=False).reused == 2  # ... and resumes its own


# ----------------------------------------------------------------------------- the preset


def _cell(policy: str, n: int = 10, scenario: str = "tracking") -> Cell:
    return Cell(scenario, policy, None, None, (), n, paper_arena_size(n), (0,), 3)


@pytest.fixture
def importable_helpers(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(REPO))
    monkeypatch.chdir(REPO)


def test_probes_skip_what_cannot_run_with_the_reason(tmp_path: Path, importable_helpers: None) -> None:
    probes = Probes(tmp_path / "probes.jsonl", Limits(step_limit=60.0, memory_limit_gib=1.0))
    cells = [_cell("apf"), _cell(f"{HELPERS}:make_hungry"), _cell(f"{HELPERS}:make_broken"), _cell("mappo", 30)]
    probes.run(cells, workers=2, report=lambda text: None)
    ok, hungry, broken, mappo = (probes[c] for c in cells)
    assert ok["skipped"] is None and ok["step_cpu_s"] > 0 and ok["step_wall_s"] > 0
    if os.path.exists("/proc/self/status"):
        assert ok["held_memory_bytes"] > 0 and ok["step_memory_bytes"] >= 0
        assert hungry["skipped"].startswith("needs more than the 1 GiB memory limit (Unable to allocate 11.9 GiB")
    assert broken["skipped"].startswith("cannot run: PolicyError") and "broken on purpose" in broken["skipped"]
    assert mappo["skipped"] is None and mappo["step_cpu_s"] > 0  # the shipped checkpoints run at any N
    slow = Probes(tmp_path / "other.jsonl", Limits(step_limit=1e-9, memory_limit_gib=1.0))
    slow.run([_cell("apf")], report=lambda text: None)
    assert "s CPU, over the 1e-09 s limit" in slow[_cell("apf")]["skipped"]
    # A rerun reads the probes back instead of running them again.
    lines = (tmp_path / "probes.jsonl").read_text().count("\n")
    Probes(tmp_path / "probes.jsonl", Limits(60.0, 1.0)).run([_cell("apf")], report=lambda text: None)
    assert (tmp_path / "probes.jsonl").read_text().count("\n") == lines


@pytest.mark.slow
def test_the_preset_runs_end_to_end_with_a_skipped_cell(
    tmp_path: Path, importable_helpers: None, capsys: pytest.CaptureFixture
) -> None:
    argv = ["scaling", "--preset", "swarm", "--n", "10", "40", "--scenarios", "coverage", "--seeds", "2"]
    argv += ["--steps", "3", "--policies", "apf", "lloyd", "--policy", f"{HELPERS}:make_broken"]
    argv += ["--out", str(tmp_path), "--no-progress", "--workers", "2"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    rows = (tmp_path / "table.csv").read_text().splitlines()
    assert rows[0].split(",")[: len(swarm_report_columns())] == swarm_report_columns()
    assert len(rows) == 1 + 2 * 3
    table = (tmp_path / "table.md").read_text()
    assert table.count("skipped: cannot run: PolicyError") == 2 and table.count("| ok |") == 4
    assert "1,000" not in table and "| 40 | 200 | 2 × 3 |" in table  # N = 40 at the paper's density: L = 200
    assert "[" in table and "cells (2 skipped or failed, 0 failed episodes)" in printed
    for name in ("probes.jsonl", "results.jsonl", "swarm_scaling.png", "study.json"):
        assert (tmp_path / name).is_file()
    manifest = json.loads((tmp_path / "study.json").read_text())
    assert manifest["preset"] == "swarm" and manifest["wall_s"] > 0
    records = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert {(r["n_agents"], r["arena_size"]) for r in records} == {(10, 100.0), (40, 200.0)}


@pytest.mark.slow
def test_a_cell_over_its_cpu_budget_is_skipped_with_the_reason(tmp_path: Path) -> None:
    argv = ["scaling", "--preset", "swarm", "--n", "10", "--scenarios", "tracking", "--seeds", "2", "--steps", "3"]
    argv += ["--policies", "apf", "--cell-limit", "1e-9", "--out", str(tmp_path), "--no-progress"]
    assert main(argv) == 0
    table = (tmp_path / "table.md").read_text()
    assert "skipped: its 2 × 3 steps would take about" in table and "over the 1e-09 s cell limit" in table
    assert not (tmp_path / "results.jsonl").exists() or not (tmp_path / "results.jsonl").read_text().strip()
    # The budget is not part of the probe: a rerun with room for the cell reuses the probe and runs it.
    lines = (tmp_path / "probes.jsonl").read_text().count("\n")
    assert main([*argv[:-5], "--out", str(tmp_path), "--no-progress"]) == 0
    assert (tmp_path / "probes.jsonl").read_text().count("\n") == lines
    assert "| ok |" in (tmp_path / "table.md").read_text()


def test_the_preset_refuses_flags_it_does_not_take(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["scaling", "--preset", "swarm", "--starts", "paper", "--out", str(tmp_path)]) == 2
    assert "--starts is invalid with --preset swarm" in capsys.readouterr().err
    assert main(["scaling", "--preset", "swarm", "--noise", "1", "--out", str(tmp_path)]) == 2
    assert main(["scaling", "--preset", "swarm", "--density", "fixed", "--n", "400", "--out", str(tmp_path)]) == 2
    assert "--density fixed is invalid for --n 400" in capsys.readouterr().err


def test_the_schedule_gives_fewer_seeds_and_steps_at_the_largest_n() -> None:
    cfg = swarm.SwarmConfig()
    assert [cfg.seeds_and_steps(n) for n in swarm.PRESET_SIZES] == [(5, 120), (5, 120), (3, 60), (3, 10)]
    assert cfg.seeds_and_steps(3_000) == (3, 60)  # a size between two rows takes the smaller one's
    cells = swarm.plan_cells(swarm.SwarmConfig(scenarios=("tracking",), policies=("apf",), sizes=(10, 10_000)))
    assert [(c.n_agents, round(c.arena_size, 2), len(c.seeds), c.steps) for c in cells] == [
        (10, 100.0, 5, 120), (10_000, 3162.28, 3, 10)
    ]  # fmt: skip


def swarm_report_columns() -> list[str]:
    from leaderboard.reports.swarm_report import COLUMNS

    return list(COLUMNS)


def test_out_of_memory_is_recognised_from_numpy_and_torch() -> None:
    from leaderboard.studies.swarm_probe import _memory_error

    torch_oom = RuntimeError(
        "[enforce fail at alloc_cpu.cpp:127] DefaultCPUAllocator: can't allocate memory: you tried"
    )
    assert _memory_error(torch_oom) is torch_oom
    try:
        try:
            raise MemoryError("Unable to allocate 11.9 GiB")
        except MemoryError as inner:
            raise ValueError("building the policy failed") from inner
    except ValueError as outer:
        assert isinstance(_memory_error(outer), MemoryError)
    assert _memory_error(ValueError("broken on purpose")) is None
