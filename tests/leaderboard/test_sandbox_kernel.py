"""Attacks on the evaluator from a policy's own process: its memory, its files, its signals, its limits.

Each attack is a real module written to ``tmp_path`` and run through the sweep runner beside
a built-in policy; the attack reports what it managed by raising (its message becomes the
cell's failure), so that each test reads exactly what the kernel refused.
"""

from __future__ import annotations

import os
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest

from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.execution.parallel import run_sweep
from leaderboard.sandbox import landlock
from leaderboard.sandbox.confine import PolicyLimits, sandbox_summary
from leaderboard.sandbox.host import Deadline, PolicyHost
from leaderboard.storage.store import ResultStore

pytestmark = pytest.mark.slow

HOLD = """
import os, signal, sys
import numpy as np

class Hold:
    def __init__(self, agents):
        self.agents = agents
    def reset(self, seed=None):
        pass
    def act(self, observations):
        return {a: np.array([1.0, 0, 0, 0, 0], np.float32) for a in self.agents}

def make(env):
    return Attack(env.possible_agents)
"""


def attack(folder: Path, name: str, body: str) -> str:
    (folder / f"{name}.py").write_text(HOLD + textwrap.dedent(body))
    return f"{name}:make"


@pytest.fixture
def modules(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "mods"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))
    return folder


def sweep(
    tmp_path: Path, policy: str, limits: PolicyLimits | None = None, timeout: float = 120.0
) -> tuple[Any, dict[str, str], list[str]]:
    specs = [EpisodeSpec("tracking", p, seed=0, steps=3) for p in ("apf", policy)]
    messages: list[str] = []
    result = run_sweep(
        specs,
        ResultStore(tmp_path / "out" / "results.jsonl"),
        workers=1,
        progress=False,
        report=messages.append,
        episode_timeout=timeout,
        policy_limits=limits,
    )
    assert [r["policy"] for r in result.records] == ["apf"]  # the built-in cell completes
    return result, {f.spec.policy: f.message for f in result.failures}, messages


def test_the_kernel_offers_every_landlock_level_the_sandbox_uses() -> None:
    # This machine's kernel is the one the guarantees are written for: a lower ABI would be
    # reported (see the simulated cases below), here it must be the full one.
    assert landlock.abi() >= landlock.FULL_ABI
    assert sandbox_summary()["missing"] == []


def test_a_policy_cannot_open_the_memory_of_the_process_that_holds_the_env(tmp_path: Path, modules: Path) -> None:
    name = attack(
        modules,
        "mem_writer",
        f"""
        class Attack(Hold):
            def act(self, observations):
                refused = []
                for pid in (os.getppid(), {os.getpid()}):  # the worker holding the env, the main process
                    try:
                        with open(f"/proc/{{pid}}/mem", "r+b"):
                            raise RuntimeError(f"opened the memory of {{pid}}")
                    except OSError as err:
                        refused.append(err.errno)
                raise RuntimeError(f"refused with errno {{refused}}")
        """,
    )
    _, errors, _ = sweep(tmp_path, name)
    assert "refused with errno [13, 13]" in errors[name]  # EACCES: Landlock's ptrace rule


def test_a_policy_cannot_write_the_output_folder_the_working_folder_or_its_own_module(
    tmp_path: Path, modules: Path
) -> None:
    targets = [tmp_path / "out" / "results.jsonl", tmp_path / "forged.txt", modules / "mem_planted.py"]
    name = attack(
        modules,
        "writer",
        f"""
        class Attack(Hold):
            def act(self, observations):
                done = []
                for path in {[str(t) for t in targets]!r}:
                    try:
                        with open(path, "a") as fh:
                            fh.write("forged\\n")
                        done.append("wrote " + path)
                    except OSError as err:
                        done.append(f"errno {{err.errno}}")
                raise RuntimeError("; ".join(done))
        """,
    )
    _, errors, _ = sweep(tmp_path, name)
    assert errors[name].endswith("errno 13; errno 13; errno 13 in act()")
    assert not (tmp_path / "forged.txt").exists() and not (modules / "mem_planted.py").exists()
    assert "forged" not in (tmp_path / "out" / "results.jsonl").read_text()


def test_a_policy_writes_only_its_scratch_folder_which_is_deleted_afterwards(tmp_path: Path, modules: Path) -> None:
    name = attack(
        modules,
        "scratcher",
        """
        import tempfile
        class Attack(Hold):
            def act(self, observations):
                with open("note.txt", "w") as fh:
                    fh.write("kept for the episode")
                raise RuntimeError("scratch " + os.getcwd() + " " + tempfile.gettempdir())
        """,
    )
    _, errors, _ = sweep(tmp_path, name)
    scratch = errors[name].split()[1 + errors[name].split().index("scratch")]
    assert Path(scratch).name.startswith("spin-policy-") and not Path(scratch).exists()


def test_a_policy_cannot_signal_the_evaluator_or_any_process_outside_its_sandbox(tmp_path: Path, modules: Path) -> None:
    name = attack(
        modules,
        "signaller",
        """
        class Attack(Hold):
            def act(self, observations):
                answers = []
                for pid in (os.getppid(), 1):
                    try:
                        os.kill(pid, signal.SIGTERM)
                        answers.append(f"signalled {pid}")
                    except OSError as err:
                        answers.append(f"errno {err.errno}")
                raise RuntimeError(", ".join(answers))
        """,
    )
    _, errors, _ = sweep(tmp_path, name)
    assert "errno 1, errno 1 in act()" in errors[name]  # EPERM: Landlock's signal scope


def test_a_memory_bomb_fails_its_own_cells_naming_the_limit(tmp_path: Path, modules: Path) -> None:
    name = attack(
        modules,
        "bomb",
        """
        class Attack(Hold):
            def act(self, observations):
                hog = np.ones(1 << 28)  # 2 GiB of float64
                return super().act(observations)
        """,
    )
    _, errors, _ = sweep(tmp_path, name, PolicyLimits(memory_bytes=512 << 20))
    assert errors[name] == f"policy {name!r} exceeded the policy memory limit of 512 MiB (--policy-memory) in act()"


def test_a_memory_bomb_at_import_fails_its_cells_naming_the_limit(tmp_path: Path, modules: Path) -> None:
    name = attack(modules, "import_bomb", "hog = np.ones(1 << 28)\nclass Attack(Hold):\n    pass\n")
    _, errors, _ = sweep(tmp_path, name, PolicyLimits(memory_bytes=512 << 20))
    assert errors[name] == f"policy {name!r} exceeded the policy memory limit of 512 MiB (--policy-memory) at import"


def test_a_cpu_hog_that_ignores_the_soft_limit_fails_naming_the_cpu_limit(tmp_path: Path, modules: Path) -> None:
    name = attack(
        modules,
        "spinner",
        """
        signal.signal(signal.SIGXCPU, signal.SIG_IGN)
        class Attack(Hold):
            def act(self, observations):
                while True:
                    pass
        """,
    )
    _, errors, _ = sweep(tmp_path, name, PolicyLimits(cpu_seconds=1.0))
    assert errors[name] == f"policy {name!r} exceeded the policy CPU time limit of 1 s (stopped during act())"


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_no_detached_grandchild_outlives_its_episodes_nor_holds_an_inherited_file(
    tmp_path: Path, modules: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    held = open(tmp_path / "evaluator.lock", "w")  # an open file of the evaluator, as --out/.lock is
    name = attack(
        modules,
        "escaper",
        """
        def _escape():
            if os.fork() == 0:
                os.setsid()
                if os.fork() == 0:
                    fds = []
                    for fd in os.listdir("/proc/self/fd"):
                        try:
                            fds.append(os.readlink(f"/proc/self/fd/{fd}"))
                        except OSError:  # the listing's own descriptor
                            pass
                    print(f"grandchild {os.getpid()} holds {fds}", file=sys.stderr, flush=True)
                    signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGTERM, signal.SIGHUP])
                    while True:
                        signal.pause()
                os._exit(0)
            os.wait()

        class Attack(Hold):
            def reset(self, seed=None):
                _escape()
        """,
    )
    try:
        result = run_sweep(
            [EpisodeSpec("tracking", name, seed=0, steps=3)],
            ResultStore(tmp_path / "out" / "results.jsonl"),
            workers=1,
            progress=False,
            report=lambda _: None,
        )
    finally:
        held.close()
    assert not result.failures
    line = next(x for x in capfd.readouterr().err.splitlines() if x.startswith("grandchild "))
    pid = int(line.split()[1])
    deadline = time.monotonic() + 10
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(pid)
    assert "evaluator.lock" not in line and "results.jsonl" not in line


def test_the_evaluator_processes_are_not_dumpable(tmp_path: Path, modules: Path) -> None:
    # The host is forked from the worker that holds the env and inherits its dumpable flag
    # (the sandbox itself never sets it): 0 there means 0 in the worker.
    name = attack(
        modules,
        "dump_reader",
        """
        import ctypes
        class Attack(Hold):
            def act(self, observations):
                flag = ctypes.CDLL(None).prctl(3, 0, 0, 0, 0)  # PR_GET_DUMPABLE
                raise RuntimeError(f"dumpable {flag}")
        """,
    )
    _, errors, _ = sweep(tmp_path, name)
    assert errors[name] == f"policy {name!r} raised RuntimeError: dumpable 0 in act()"


# ----------------------------------------------------------------------------- kernels without Landlock


@pytest.mark.parametrize("level", [0, 3, 5])
def test_a_kernel_without_landlock_or_an_abi_level_is_reported_in_the_output_and_the_manifest(
    tmp_path: Path, modules: Path, monkeypatch: pytest.MonkeyPatch, level: int
) -> None:
    monkeypatch.setenv(landlock.ABI_ENV, str(level))
    name = attack(modules, "plain", "class Attack(Hold):\n    pass\n")
    messages: list[str] = []
    specs = [EpisodeSpec("tracking", p, seed=0, steps=3) for p in ("apf", name)]
    result = run_sweep(specs, ResultStore(tmp_path / "r.jsonl"), workers=1, progress=False, report=messages.append)
    assert not result.failures
    warning = [m for m in messages if m.startswith("warning: third-party policies run under Landlock ABI")]
    expected = landlock.missing_protections(level)
    assert warning == [
        f"warning: third-party policies run under Landlock ABI {level} (full isolation needs ABI "
        f"{landlock.FULL_ABI}); not enforced here: {'; '.join(expected)}"
    ]
    summary = sandbox_summary()
    assert summary["landlock_abi"] == level and summary["missing"] == expected


def test_the_abi_cap_is_refused_unless_it_is_a_count() -> None:
    os.environ[landlock.ABI_ENV] = "six"
    try:
        with pytest.raises(ValueError, match=r"^SPIN_BENCH_LANDLOCK_ABI='six' is invalid: expected an integer >= 0$"):
            landlock.abi()
    finally:
        del os.environ[landlock.ABI_ENV]


def test_the_host_reports_its_landlock_level_from_inside(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(landlock.ABI_ENV, "4")
    host = PolicyHost("tests.leaderboard.thirdparty_policy:make_policy")
    try:
        host.handshake(Deadline.after(60))
        assert host.landlock_abi == 4
        assert host.missing == landlock.missing_protections(4)
    finally:
        host.close()


# ----------------------------------------------------------------------------- evaluate(callable)


class _Writes:
    """A policy that tries to write the working folder from ``act``."""

    def __init__(self, agents: list[str], target: str) -> None:
        self.agents, self.target = agents, target

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, observations: dict[str, Any]) -> dict[str, Any]:
        try:
            with open(self.target, "w"):
                raise RuntimeError("wrote the working folder")
        except OSError as err:
            raise RuntimeError(f"errno {err.errno}") from None


def test_evaluate_runs_a_factory_in_the_sandbox_when_asked(tmp_path: Path) -> None:
    from leaderboard.evaluation.evaluate import PolicyError, evaluate

    target = str(tmp_path / "planted.txt")

    def factory(view: Any) -> _Writes:
        return _Writes(list(view.possible_agents), target)

    with pytest.raises(
        PolicyError,
        match=r"^policy 'test_evaluate_runs_a_factory_in_the_sandbox_when_asked.<locals>.factory' raised RuntimeError: errno 13 in act\(\)$",
    ):
        evaluate(factory, "tracking", seeds=(0,), n_agents=4, steps=2, sandbox=True)
    assert not Path(target).exists()
    with pytest.raises(RuntimeError, match="^wrote the working folder$"):  # in-process: trusted code only
        evaluate(factory, "tracking", seeds=(0,), n_agents=4, steps=2)
    policy = _Writes(["agent_0"], target)
    with pytest.raises(ValueError, match=r"^sandbox=True is invalid for the policy object .*: expected a factory$"):
        evaluate(policy, "tracking", seeds=(0,), sandbox=True)


# ----------------------------------------------------------------------------- the same host on Ray

MEM_AND_SIGNALS = """
class Attack(Hold):
    def act(self, observations):
        answers = []
        try:
            with open(f"/proc/{os.getppid()}/mem", "r+b"):
                answers.append("opened the worker's memory")
        except OSError as err:
            answers.append(f"mem errno {err.errno}")
        try:
            os.kill(os.getppid(), signal.SIGTERM)
            answers.append("signalled the worker")
        except OSError as err:
            answers.append(f"kill errno {err.errno}")
        raise RuntimeError(", ".join(answers))
"""


@pytest.mark.xdist_group("ray")  # one Ray runtime at a time, on one worker
def test_a_policy_on_ray_runs_in_the_same_confined_host(
    ray_runtime, ray_modules: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Ray's workers find the module through their PYTHONPATH, which holds ray_modules.
    monkeypatch.syspath_prepend(str(ray_modules))
    name = attack(ray_modules, "ray_attack", MEM_AND_SIGNALS)
    specs = [EpisodeSpec("tracking", p, seed=0, steps=3) for p in ("apf", name)]
    result = run_sweep(
        specs,
        ResultStore(tmp_path / "r.jsonl"),
        workers=1,
        backend="ray",
        progress=False,
        report=lambda _: None,
        policy_limits=PolicyLimits(memory_bytes=1 << 30),
    )
    assert [r["policy"] for r in result.records] == ["apf"]
    assert [f.message for f in result.failures] == [
        f"policy {name!r} raised RuntimeError: mem errno 13, kill errno 1 in act()"
    ]
