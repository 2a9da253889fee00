"""The CLI tells the truth: exit codes, what was written, errors.jsonl, the --out lock, sys.path, kill -9."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO

import pytest

from leaderboard.cli import (
    EXIT_FAILED_CELLS,
    EXIT_IN_USE,
    EXIT_NOTHING_WRITTEN,
    EXIT_OK,
    _policy_path,
    main,
)
from leaderboard.storage.files import folder_lock

REPO = Path(__file__).resolve().parents[2]
QUICK = ["--scenarios", "tracking", "--seeds", "1", "--steps", "3", "--no-progress", "--no-figures", "--workers", "1"]
BROKEN = "def make(env):\n    raise RuntimeError('broken on purpose')\n"
SLEEPY = """
import sys, time

class Sleepy:
    def __init__(self, agents):
        self.agents = agents
    def reset(self, seed=None):
        pass
    def act(self, observations):
        sys.stderr.write("acting\\n")  # the sandbox lets it write nothing but its scratch folder
        sys.stderr.flush()
        time.sleep(3600)

def make(env):
    return Sleepy(env.possible_agents)
"""


@pytest.fixture(autouse=True)
def _keep_sys_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "path", list(sys.path))  # main() edits sys.path


@pytest.fixture
def here(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "broken_policy.py").write_text(BROKEN)
    return tmp_path


# ----------------------------------------------------------------------------- 9. honest output


@pytest.mark.slow
def test_when_every_cell_fails_nothing_is_claimed_and_stale_tables_go(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = here / "out"
    out.mkdir()
    (out / "table.md").write_text("| an earlier run's table |\n")
    args = ["run", "--policies", "broken_policy:make", "--out", str(out), *QUICK]
    assert main(args) == EXIT_NOTHING_WRITTEN
    captured = capsys.readouterr()
    assert "wrote" not in captured.out and "no table was written" in captured.err
    assert "removed the earlier run's table.md" in captured.err and not (out / "table.md").exists()
    assert main(args) == EXIT_NOTHING_WRITTEN  # errors.jsonl keeps both runs' failures
    errors = [json.loads(line) for line in (out / "errors.jsonl").read_text().splitlines()]
    assert len(errors) == 2 and all("broken on purpose" in e["error"] and e["time"] for e in errors)


@pytest.mark.slow
def test_a_run_says_exactly_what_it_wrote(here: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = here / "out"
    assert main(["run", "--policies", "apf", "--policy", "broken_policy:make", "--out", str(out), *QUICK]) == (
        EXIT_FAILED_CELLS
    )
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert "(0 from an earlier run, 1 failed)" in last
    assert "; wrote table.md, table.csv, summary.csv, " in last and last.endswith(", errors.jsonl (appended)")
    for name in ("table.md", "table.csv", "summary.csv", "errors.jsonl"):
        assert (out / name).is_file()


def test_an_unwritable_out_is_a_one_line_error(here: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (here / "a_file").write_text("")
    assert main(["run", "--policies", "apf", "--out", str(here / "a_file" / "out"), *QUICK]) == EXIT_NOTHING_WRITTEN
    err = capsys.readouterr().err.strip()
    assert err.startswith("spin-leaderboard: error: cannot write to --out") and len(err.splitlines()) == 1


def test_a_second_run_on_the_same_out_refuses_while_the_first_holds_it(
    here: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = here / "out"
    with folder_lock(out):
        assert main(["run", "--policies", "apf", "--out", str(out), *QUICK]) == EXIT_IN_USE
        assert f"is in use by process {os.getpid()}" in capsys.readouterr().err
        assert not (out / "results.jsonl").exists()
    assert main(["run", "--policies", "apf", "--out", str(out), *QUICK]) == EXIT_OK  # released


# ----------------------------------------------------------------------------- 8. sys.path


def test_the_current_directory_is_on_sys_path_only_for_a_third_party_policy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    cwd = os.path.realpath(tmp_path)
    sys.path.insert(0, "")  # what python -m and python -c do
    _policy_path(argparse.Namespace(policy=[], policies=["apf"]))
    assert all(os.path.realpath(p or ".") != cwd for p in sys.path)
    _policy_path(argparse.Namespace(policy=["my_policy:make"], policies=None))
    assert sys.path[0] == cwd


@pytest.mark.slow
def test_a_torch_py_in_the_current_directory_never_runs(tmp_path: Path) -> None:
    (tmp_path / "torch.py").write_text("import pathlib\npathlib.Path('hijacked').touch()\nraise ImportError('fake')\n")
    run = subprocess.run(
        [sys.executable, "-c", "import sys; from leaderboard.cli import main; sys.exit(main(sys.argv[1:]))"]
        + ["run", "--policies", "mappo", "--out", "out", *QUICK],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert run.returncode == 0, run.stderr
    assert not (tmp_path / "hijacked").exists()
    assert "| Tracking | MAPPO |" in run.stdout


# ----------------------------------------------------------------------------- 4. kill -9


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            tree.setdefault(int(fields[1]), []).append(int(entry.name))
    return tree


def _descendants(pid: int) -> list[int]:
    tree, found, todo = _children(), [], [pid]
    while todo:
        kids = tree.get(todo.pop(), [])
        found += kids
        todo += kids
    return sorted(found)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
def test_workers_and_policy_processes_end_when_the_main_process_is_killed(tmp_path: Path) -> None:
    (tmp_path / "sleepy_policy.py").write_text(SLEEPY)
    main_process = subprocess.Popen(
        [sys.executable, "-m", "leaderboard", "run", "--policies", "apf", "--policy", "sleepy_policy:make"]
        + ["--out", "out", *QUICK[:-1], "2"],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        start_new_session=True,
    )
    acting = threading.Event()

    def watch(stream: IO[bytes]) -> None:
        for line in stream:
            if line.strip() == b"acting":
                acting.set()

    assert main_process.stderr is not None
    threading.Thread(target=watch, args=(main_process.stderr,), daemon=True).start()
    try:
        assert acting.wait(240), "the policy never started acting"
        spawned = _descendants(main_process.pid)
        assert len(spawned) >= 2  # a worker, and the policy's own process under it
        os.kill(main_process.pid, signal.SIGKILL)
        main_process.wait(timeout=30)
        deadline = time.monotonic() + 20
        while any(_alive(p) for p in spawned) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [p for p in spawned if _alive(p)]
    finally:
        if main_process.poll() is None:
            os.killpg(main_process.pid, signal.SIGKILL)
