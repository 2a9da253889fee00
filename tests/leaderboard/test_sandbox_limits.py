"""The sandbox's settings from the refusing side: sizes, limits, flags, and a hang that leaves a grandchild."""

from __future__ import annotations

import textwrap
import time
from pathlib import Path

import pytest

from leaderboard.argtypes import memory_size
from leaderboard.cli import build_parser
from leaderboard.cli.base import run_options
from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.execution.parallel import run_sweep
from leaderboard.sandbox.confine import GIB, PolicyLimits, format_bytes
from leaderboard.storage.store import ResultStore


@pytest.mark.parametrize(
    ("text", "value"),
    [("4GiB", 4 * GIB), ("4G", 4 * GIB), ("512MiB", 512 << 20), ("512m", 512 << 20), ("1MiB", 1 << 20)],
)
def test_memory_sizes_in_their_units(text: str, value: int) -> None:
    assert memory_size(text) == value


@pytest.mark.parametrize("text", ["1048575", "0.5MiB", "-4GiB", "4 TB", "lots", "nan", "1048576PiB"])
def test_a_size_below_one_mib_or_without_a_unit_we_know_is_refused(text: str) -> None:
    message = f"expected a size of at least 1 MiB such as 4GiB or 512MiB, got {text!r}"
    with pytest.raises(ValueError, match=f"^{message.replace('.', '[.]')}$"):
        memory_size(text)
    assert memory_size("1048576") == 1 << 20  # exactly one MiB in bytes: accepted


def test_the_cli_flags_reach_the_limits_and_bad_ones_are_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    args = build_parser().parse_args(["run", "--policy-memory", "512MiB", "--policy-cpu", "30"])
    assert run_options(args).policy_limits == PolicyLimits(memory_bytes=512 << 20, cpu_seconds=30.0)
    assert run_options(build_parser().parse_args(["run"])).policy_limits == PolicyLimits()
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--policy-memory", "1K"])
    assert "argument --policy-memory: expected a size of at least 1 MiB" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--policy-cpu", "0"])
    assert "argument --policy-cpu:" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [
        ("memory_bytes", (1 << 20) - 1, "an integer >= 1 MiB"),
        ("memory_bytes", 4.0 * GIB, "an integer >= 1 MiB"),
        ("cpu_seconds", 0.0, "a finite number of seconds > 0"),
        ("cpu_seconds", float("inf"), "a finite number of seconds > 0"),
        ("processes", 0, "an integer >= 1"),
    ],
)
def test_policy_limits_refuse_values_off_the_line(field: str, value: object, allowed: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}={value!r} is invalid: expected {allowed}$"):
        PolicyLimits(**{field: value})  # type: ignore[arg-type]
    assert PolicyLimits(memory_bytes=1 << 20, processes=1).memory_bytes == 1 << 20  # on the line


def test_the_limit_messages_name_the_limit_and_its_flag() -> None:
    assert PolicyLimits().memory_message() == "exceeded the policy memory limit of 4 GiB (--policy-memory)"
    assert PolicyLimits(cpu_seconds=2.5).cpu_message() == "exceeded the policy CPU time limit of 2.5 s"
    assert [format_bytes(n) for n in (GIB, 3 << 20, 1 << 10, 1000, (1 << 20) + 1)] == [
        "1 GiB", "3 MiB", "1 KiB", "1000 bytes", "1048577 bytes"
    ]  # fmt: skip


def test_verify_takes_the_options_that_change_an_episode() -> None:
    args = build_parser().parse_args(
        ["verify", "--policy", "apf", "--noise", "0.5", "1", "--dropout", "0.4", "--n", "6", "--steps", "9"]
        + ["--arena-size", "80"]
    )
    assert (args.noise, args.dropout, args.n, args.steps, args.arena_size) == ([0.5, 1.0], [0.4], [6], 9, 80.0)


HANGS_WITH_A_GRANDCHILD = """
import os, sys, time
import numpy as np

class Hangs:
    def __init__(self, agents):
        self.agents = agents
    def reset(self, seed=None):
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                print(f"grandchild {os.getpid()}", file=sys.stderr, flush=True)
                time.sleep(3600)
            os._exit(0)
        os.wait()
    def act(self, observations):
        time.sleep(3600)

def make(env):
    return Hangs(env.possible_agents)
"""


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
def test_a_policy_that_hangs_past_the_timeout_takes_its_detached_grandchild_with_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "hangs_policy.py").write_text(textwrap.dedent(HANGS_WITH_A_GRANDCHILD))
    monkeypatch.syspath_prepend(str(tmp_path))
    specs = [EpisodeSpec("tracking", p, seed=0, steps=3) for p in ("apf", "hangs_policy:make")]
    result = run_sweep(
        specs, ResultStore(tmp_path / "r.jsonl"), workers=1, progress=False, report=lambda _: None, episode_timeout=4
    )
    assert [r["policy"] for r in result.records] == ["apf"]
    assert "did not finish within the episode timeout of 4 s" in result.failures[0].message
    pid = int(next(x for x in capfd.readouterr().err.splitlines() if x.startswith("grandchild ")).split()[1])
    deadline = time.monotonic() + 10
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(pid)
