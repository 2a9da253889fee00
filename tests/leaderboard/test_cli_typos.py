"""A mistyped subcommand or flag of spin-leaderboard is a usage error that lists the valid ones and names the closest."""

from __future__ import annotations

import sys

import pytest

from leaderboard.cli import COMMANDS, main
from spin_envs.config import did_you_mean, unknown_name

RUN_FLAGS = (
    "--help, --preset, --scenarios, --policies, --policy, --seeds, --first-seed, --n, --steps, --noise, --dropout, "
    "--coupling, --mapper, --mappo-checkpoints, --starts, --density, --arena-size, --workers, --backend, --address, "
    "--episode-timeout, --policy-memory, --policy-cpu, --out, --no-progress, --no-figures"
)


@pytest.fixture(autouse=True)
def _keep_sys_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "path", list(sys.path))  # main() may put the cwd on sys.path


def _usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The last line of stderr for ``spin-leaderboard argv``, which must exit with status 2."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err.strip().splitlines()[-1]


def test_a_mistyped_subcommand_lists_them_and_suggests_the_closest(capsys: pytest.CaptureFixture[str]) -> None:
    assert _usage_error(["rnu"], capsys) == (
        "spin-leaderboard: error: unknown subcommand 'rnu': expected one of run, stress, robustness, scaling, "
        "tensor-bench, diagnostics, site, latency, verify, ablation, budget, faults. Did you mean 'run'?"
    )


def test_a_word_near_no_subcommand_lists_them_without_a_guess(capsys: pytest.CaptureFixture[str]) -> None:
    assert _usage_error(["zzz", "--seeds", "2"], capsys) == (
        f"spin-leaderboard: error: unknown subcommand 'zzz': expected one of {', '.join(COMMANDS)}."
    )


@pytest.mark.parametrize("argv", [["run", "--sedes", "2"], ["--sedes", "2"], ["--sedes=2"]])
def test_a_mistyped_flag_lists_the_subcommands_flags(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert _usage_error(argv, capsys) == (
        f"spin-leaderboard run: error: unknown option '--sedes': expected one of {RUN_FLAGS}. "
        "Did you mean '--seeds' or '--steps'?"
    )


def test_a_flag_of_another_subcommand_is_named_against_this_ones(capsys: pytest.CaptureFixture[str]) -> None:
    assert _usage_error(["site", "--from", "x", "--outt", "y"], capsys) == (
        "spin-leaderboard site: error: unknown option '--outt': expected one of --help, --from, --out. "
        "Did you mean '--out'?"
    )


def test_a_stray_word_after_the_flags_keeps_argparses_message(capsys: pytest.CaptureFixture[str]) -> None:
    assert _usage_error(["run", "--seeds", "2", "extra"], capsys) == (
        "spin-leaderboard run: error: unrecognized arguments: extra"
    )


def test_the_suggestion_is_the_one_spin_envs_gives_for_ids() -> None:
    assert (
        did_you_mean("spin/Trackin-v0", ["spin/Tracking-v0", "spin/MultiGoal-v0"])
        == " Did you mean 'spin/Tracking-v0'?"
    )
    assert did_you_mean("qqq", ["run"]) == ""
    assert unknown_name("option", "--x", ["--y"]) == "unknown option '--x': expected one of --y."
