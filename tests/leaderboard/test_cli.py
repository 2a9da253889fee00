"""The spin-leaderboard CLI: help, bad input, third-party policies, every subcommand, kill and resume."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from leaderboard.cli import SUBCOMMANDS, build_parser, main
from leaderboard.storage.store import ResultStore

REPO = Path(__file__).resolve().parents[2]
QUICK = ["--no-progress", "--steps", "12", "--seeds", "1"]


@pytest.fixture(autouse=True)
def _keep_sys_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "path", list(sys.path))  # main() puts the cwd on sys.path


def _records(out: Path) -> list[dict]:
    # Lenient: a kill in the middle of an append may leave one cut-off line, which a rerun reports and redoes.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ResultStore(out / "results.jsonl").load(strict=False).records


def test_every_flag_of_every_subcommand_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == set(SUBCOMMANDS)
    for name, p in sub.choices.items():
        for action in p._actions:
            assert action.help, f"{name}: {action.option_strings} has no help"
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert all(name in text for name in SUBCOMMANDS)
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    for flag in (
        "--scenarios",
        "--policies",
        "--policy",
        "--seeds",
        "--n",
        "--steps",
        "--noise",
        "--dropout",
        "--coupling",
        "--mapper",
        "--workers",
        "--backend",
        "--address",
        "--out",
    ):
        assert flag in text


@pytest.mark.slow
def test_python_dash_m_leaderboard_prints_help() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "leaderboard", "stress", "--help"], capture_output=True, text=True, cwd=REPO, timeout=120
    )
    assert done.returncode == 0 and "--n" in done.stdout and "Table 2" in done.stdout


@pytest.mark.parametrize(
    ("flag", "value", "valid"), [("--scenarios", "swarming", "multi_goal"), ("--policies", "ppo", "cbba")]
)
def test_unknown_names_list_the_valid_ones(
    flag: str, value: str, valid: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["run", flag, value])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert value in err and valid in err


@pytest.mark.slow
def test_run_prints_table_1_next_to_the_paper(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # No subcommand means "run"; the paper's rows need the paper's horizon, so T stays 120 here.
    code = main(
        ["--policies", "apf", "cbba", "--seeds", "1", "--out", str(tmp_path), "--no-progress", "--workers", "2"]
    )
    assert code == 0
    out = capsys.readouterr().out
    for row in (
        "| Tracking | APF | spin-bench |",
        "| Tracking | APF | paper |",
        "| Dispersion | CBBA | paper |",
        "| Multi-Goal | CBBA | spin-bench |",
    ):
        assert row in out
    assert "4.621" in out  # APF's final tracking distance in the paper
    for name in ("results.jsonl", "table.md", "table.csv", "summary.csv", "table1.png"):
        assert (tmp_path / name).is_file(), name
    records = _records(tmp_path)
    assert len(records) == 6
    assert {
        "scenario",
        "policy",
        "n_agents",
        "seed",
        "steps",
        "noise_sigma",
        "dropout_rate",
        "coupling",
        "version",
        "git_revision",
        "final",
        "traces",
        "timing",
    } <= set(records[0])


@pytest.mark.slow
def test_a_third_party_module_in_the_current_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    source = (REPO / "tests" / "leaderboard" / "thirdparty_policy.py").read_text()
    (tmp_path / "my_swarm_policy.py").write_text(source)
    monkeypatch.chdir(tmp_path)
    code = main(
        [
            "run",
            "--scenarios",
            "tracking",
            "--policies",
            "apf",
            "--policy",
            "my_swarm_policy:make_policy",
            "--out",
            "out",
            *QUICK,
        ]
    )
    assert code == 0
    assert "| Tracking | my_swarm_policy:make_policy | spin-bench |" in capsys.readouterr().out
    assert sorted(r["policy"] for r in _records(tmp_path / "out")) == ["apf", "my_swarm_policy:make_policy"]


@pytest.mark.slow
def test_a_misbehaving_third_party_policy_fails_its_cells_and_the_rest_complete(tmp_path: Path) -> None:
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "leaderboard",
            "run",
            "--scenarios",
            "tracking",
            "coverage",
            "--policies",
            "apf",
            "--policy",
            "tests.leaderboard.thirdparty_policy:make_policy",
            "--policy",
            "tests.leaderboard.thirdparty_policy:make_bad_policy",
            "--policy",
            "nowhere_to_be_found:make",
            "--out",
            str(tmp_path),
            *QUICK,
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert done.returncode == 1, done.stderr
    assert "make_bad_policy' failed 2 episode(s)" in done.stderr and "outside the action space" in done.stderr
    assert "cannot import the module of policy 'nowhere_to_be_found:make'" in done.stderr
    assert sorted({r["policy"] for r in _records(tmp_path)}) == [
        "apf",
        "tests.leaderboard.thirdparty_policy:make_policy",
    ]
    assert "Failed cells" in (tmp_path / "table.md").read_text()
    assert len((tmp_path / "errors.jsonl").read_text().splitlines()) == 4


@pytest.mark.slow
@pytest.mark.parametrize(
    ("study", "flags", "pngs"),
    [
        ("stress", ["--n", "12", "--scenarios", "tracking", "coverage"], ["stress.png"]),
        (
            "robustness",
            ["--noise", "0", "1", "--dropout", "0", "0.5"],
            ["robustness_noise.png", "robustness_dropout.png"],
        ),
        ("scaling", ["--n", "4", "6", "--scenarios", "multi_goal"], ["scaling.png"]),
        (
            "diagnostics",
            ["--scenarios", "tracking", "coverage"],
            ["diagnostics_tracking.png", "diagnostics_coverage.png"],
        ),
        (
            "tensor-bench",
            ["--sizes", "2", "3", "--seeds", "1", "--repeats", "2", "--no-progress"],
            ["tensor_bench.png"],
        ),
    ],
)
def test_every_subcommand_writes_its_tables_and_figures(
    study: str, flags: list[str], pngs: list[str], tmp_path: Path
) -> None:
    args = [study, *flags, "--out", str(tmp_path)]
    if study != "tensor-bench":
        args += ["--policies", "apf", "cbba", *QUICK]
    assert main(args) == 0
    for name in ["results.jsonl", "table.md", "table.csv", "summary.csv", *pngs]:
        assert (tmp_path / name).stat().st_size > 0, name


def _run_cli(out: Path, *extra: str) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "leaderboard",
        "run",
        "--scenarios",
        "tracking",
        "multi_goal",
        "--policies",
        "apf",
        "cbba",
        "--seeds",
        "4",
        "--steps",
        "60",
        "--workers",
        "1",
        "--no-progress",
        "--no-figures",
        "--out",
        str(out),
    ]
    return subprocess.Popen(
        [*cmd, *extra],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        start_new_session=True,
    )


def _comparable(out: Path) -> list[dict]:
    records = [{k: v for k, v in r.items() if k not in ("timing", "git_revision")} for r in _records(out)]
    return sorted(records, key=lambda r: (r["scenario"], r["policy"], r["seed"]))


@pytest.mark.slow
def test_a_killed_run_resumes_to_the_uninterrupted_results(tmp_path: Path) -> None:
    whole = _run_cli(tmp_path / "whole")
    killed = _run_cli(tmp_path / "killed")
    results = tmp_path / "killed" / "results.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and killed.poll() is None:
        if results.exists() and results.read_text().count("\n") >= 3:
            break
        time.sleep(0.02)
    assert killed.poll() is None, "the run finished before it could be interrupted"
    os.killpg(killed.pid, signal.SIGKILL)
    killed.wait(timeout=60)
    finished_before = results.read_text().count("\n")
    assert 3 <= finished_before < 16
    assert _run_cli(tmp_path / "killed").wait(timeout=300) == 0
    assert whole.wait(timeout=300) == 0
    assert len(_records(tmp_path / "killed")) == 16
    assert _comparable(tmp_path / "killed") == _comparable(tmp_path / "whole")
