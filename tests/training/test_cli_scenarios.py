"""``spin-mappo-train --scenario`` takes what the leaderboard takes: a short name, an id, ``module:id``."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

import spin_envs
from mappo_training.cli import build_parser

USER_DIR = Path(__file__).resolve().parents[1] / "envs"


def _scenario(name: str, tmp_path: Path) -> str:
    return build_parser().parse_args(["--scenario", name, "--out", str(tmp_path)]).scenario


@pytest.mark.parametrize(("given", "short"), [("tracking", "tracking"), ("spin/MultiGoal-v0", "multi_goal")])
def test_a_short_name_or_a_registered_id(given: str, short: str, tmp_path: Path) -> None:
    assert _scenario(given, tmp_path) == short


def test_module_colon_id_registers_a_scenario_of_ones_own(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(USER_DIR)  # the command puts the current directory on sys.path for the module
    monkeypatch.setattr(sys, "path", list(sys.path))
    monkeypatch.delitem(sys.modules, "user_scenario", raising=False)
    try:
        assert _scenario("user_scenario:user/Ring-v0", tmp_path) == "ring"
    finally:
        spin_envs.deregister("user/Ring-v0")
        sys.modules.pop("user_scenario", None)


@pytest.mark.parametrize(
    ("given", "message"),
    [("nowhere", "unknown scenario 'nowhere'"), ("no_such_module:x/Y-v0", "cannot import module 'no_such_module'")],
)
def test_a_bad_scenario_is_a_usage_error(
    given: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        _scenario(given, tmp_path)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_a_mistyped_flag_lists_the_flags_and_suggests_the_closest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mappo_training.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--scenario", "tracking", "--out", str(tmp_path), "--frmaes", "96"])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "spin-mappo-train: error: unknown option '--frmaes': expected one of --help, --scenario, --frames, --seed, "
        "--out, --n-agents, --resume, --set, --export, --validated-n, --snapshots, --backend, --workers, --address, "
        "--threads, --device, --env-threads, --no-progress. Did you mean '--frames'?"
    )


def test_a_mistyped_scenario_names_the_closest(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        _scenario("trackin", tmp_path)
    assert capsys.readouterr().err.strip().endswith("or module:id. Did you mean 'tracking'?")


@pytest.mark.slow
def test_a_scenario_of_ones_own_trains_and_its_run_records_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mappo_training.cli import main

    monkeypatch.chdir(USER_DIR)
    monkeypatch.setattr(sys, "path", list(sys.path))
    monkeypatch.delitem(sys.modules, "user_scenario", raising=False)
    out = tmp_path / "ring"
    tiny = ["--set", "n_envs=2", "--set", "max_cycles=16", "--set", "minibatch_frames=32", "--no-progress"]
    try:
        assert main(["--scenario", "user_scenario:user/Ring-v0", "--out", str(out), "--frames", "96", *tiny]) == 0
    finally:
        spin_envs.deregister("user/Ring-v0")
        sys.modules.pop("user_scenario", None)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "ring" and summary["frames"] == 96 and summary["iteration"] == 3
    assert all(math.isfinite(summary["eval"][k]) for k in ("final_mean", "initial_mean"))
    assert (out / "checkpoint.pt").is_file()
