"""Hostile third-party policies: peeking at the env, hanging, exiting, killing their process.

Every module is written by the test into ``tmp_path``. Each sweep is tiny (N = 10, a few
steps, one seed) and runs a built-in policy beside the hostile one, to show that only the
hostile one's cells fail and the others complete.
"""

from __future__ import annotations

import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from leaderboard.evaluation.evaluate import EpisodeSpec, PolicyError, evaluate
from leaderboard.execution.parallel import run_sweep
from leaderboard.sandbox.factories import check_actions
from leaderboard.sandbox.view import EnvDescription, EnvStateHidden, PolicyEnvView
from leaderboard.storage.store import ResultStore

STEPS = 4

HONEST = """
import numpy as np

class Hold:
    def __init__(self, agents):
        self.agents = agents
    def reset(self, seed=None):
        pass
    def act(self, observations):
        return {a: np.array([1.0, 0, 0, 0, 0], np.float32) for a in self.agents}
"""


def write_module(folder: Path, name: str, body: str) -> str:
    (folder / f"{name}.py").write_text(HONEST + textwrap.dedent(body))
    return name


@pytest.fixture
def modules(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "mods"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))  # forked hosts inherit sys.path
    return folder


def sweep(tmp_path: Path, policies: list[str], timeout: float = 120.0, workers: int = 2) -> tuple[Any, list[str]]:
    specs = [EpisodeSpec("tracking", p, seed=0, steps=STEPS) for p in ["apf", *policies]]
    messages: list[str] = []
    result = run_sweep(
        specs,
        ResultStore(tmp_path / "results.jsonl"),
        workers=workers,
        progress=False,
        report=messages.append,
        episode_timeout=timeout,
    )
    return result, messages


def errors_of(result: Any) -> dict[str, str]:
    return {f.spec.policy: f.message for f in result.failures}


# ----------------------------------------------------------------------------- 2. observation-only


@pytest.mark.slow
def test_a_factory_that_reads_the_true_state_fails_with_a_clear_error(tmp_path: Path, modules: Path) -> None:
    peek = write_module(
        modules,
        "peeking_policy",
        """
        def make(env):
            env.unwrapped.positions  # the true state: refused
            return Hold(env.possible_agents)

        def make_later(env):
            return Later(env)

        class Later(Hold):
            def __init__(self, env):
                super().__init__(env.possible_agents)
                self.env = env
            def act(self, observations):
                self.env.targets
        """,
    )
    result, _ = sweep(tmp_path, [f"{peek}:make", f"{peek}:make_later"])
    errors = errors_of(result)
    assert [r["policy"] for r in result.records] == ["apf"]
    assert "env.positions is not available to a policy" in errors[f"{peek}:make"]
    assert "observation-only view" in errors[f"{peek}:make_later"] and "env.targets" in errors[f"{peek}:make_later"]


@pytest.mark.slow
def test_the_policy_process_never_holds_the_env(
    tmp_path: Path, modules: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    # A cleverer peek: search the interpreter's heap for an env whose first agent stands where the
    # observation says. The evaluator keeps the env in its own process, so none is found. (The
    # policy may write no file outside its scratch folder: it reports on stderr.)
    spy = write_module(
        modules,
        "heap_spy",
        """
        import gc, sys
        from spin_envs import SwarmEnv

        def make(env):
            return Spy(env.possible_agents)

        class Spy(Hold):
            def act(self, observations):
                own = observations["agent_0"][0:2]
                live = 0
                for obj in gc.get_objects():
                    if isinstance(obj, SwarmEnv):
                        try:
                            live += bool(abs(obj.positions[0] - own).max() < 1e-4)
                        except Exception:
                            pass
                print(f"heap spy: {live} {sorted(observations)[:1]}", file=sys.stderr, flush=True)
                return super().act(observations)
        """,
    )
    result, _ = sweep(tmp_path, [f"{spy}:make"])
    assert not result.failures
    lines = [x for x in capfd.readouterr().err.splitlines() if x.startswith("heap spy: ")]
    assert len(lines) == STEPS and all(line == "heap spy: 0 ['agent_0']" for line in lines)


def test_the_view_offers_the_description_and_refuses_the_state() -> None:
    import spin_envs

    env = spin_envs.make("multi_goal", noise_sigma=1.0)
    view = PolicyEnvView(EnvDescription.of(env))
    assert view.possible_agents == env.possible_agents and view.config == env.unwrapped.config
    assert view.observation_space("agent_3") is env.observation_space("agent_3")
    assert "goal" in view.description and view.unwrapped is view
    for name in ("positions", "velocities", "targets", "state", "task_metric", "world", "env", "reset", "step"):
        with pytest.raises(EnvStateHidden, match=f"env.{name} is not available"):
            getattr(view.unwrapped, name)
    with pytest.raises(AttributeError, match="it offers possible_agents"):
        view.anything_else  # noqa: B018
    with pytest.raises(PolicyError, match="observation-only view"):  # in-process factories get the view too
        evaluate(lambda e: e.unwrapped.positions, env, [0], steps=STEPS)


# ----------------------------------------------------------------------------- 3. time limits


@pytest.mark.slow
def test_hangs_in_act_and_at_import_fail_only_their_own_cells(tmp_path: Path, modules: Path) -> None:
    sleepy = write_module(
        modules,
        "sleepy_policy",
        """
        import time

        def make(env):
            return Sleepy(env.possible_agents)

        class Sleepy(Hold):
            def act(self, observations):
                time.sleep(3600)
        """,
    )
    (modules / "hangs_on_import.py").write_text("import time\ntime.sleep(3600)\ndef make(env): pass\n")
    start = time.monotonic()
    result, _ = sweep(tmp_path, [f"{sleepy}:make", "hangs_on_import:make"], timeout=3.0)
    assert time.monotonic() - start < 40
    assert [r["policy"] for r in result.records] == ["apf"]
    errors = errors_of(result)
    assert "did not finish within the episode timeout of 3 s (stopped during " in errors[f"{sleepy}:make"]
    assert "stopped during the import of its module" in errors["hangs_on_import:make"]


# ----------------------------------------------------------------------------- 4. exits


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_exits_and_interrupts_fail_only_their_own_cells(tmp_path: Path, modules: Path, workers: int) -> None:
    write_module(
        modules,
        "exiting_policy",
        """
        import os

        class Raiser(Hold):
            error = None
            def act(self, observations):
                raise self.error

        def sys_exit(env):
            policy = Raiser(env.possible_agents)
            policy.error = SystemExit(3)
            return policy

        def interrupt(env):
            policy = Raiser(env.possible_agents)
            policy.error = KeyboardInterrupt()
            return policy

        def hard_exit(env):
            policy = Hold(env.possible_agents)
            policy.act = lambda observations: os._exit(7)
            return policy
        """,
    )
    (modules / "exits_on_import.py").write_text("raise SystemExit(5)\n")
    policies = [f"exiting_policy:{f}" for f in ("sys_exit", "interrupt", "hard_exit")] + ["exits_on_import:make"]
    result, messages = sweep(tmp_path, policies, workers=workers)
    assert [r["policy"] for r in result.records] == ["apf"], errors_of(result).get("apf")  # the sweep went on
    errors = errors_of(result)
    assert "raised SystemExit: 3 in act()" in errors["exiting_policy:sys_exit"]
    assert "raised KeyboardInterrupt in act()" in errors["exiting_policy:interrupt"]
    assert "ended during act() (exit code 7)" in errors["exiting_policy:hard_exit"]
    assert "cannot import the module of policy 'exits_on_import:make': SystemExit: 5" in errors["exits_on_import:make"]
    assert sum(m.startswith("error: policy") for m in messages) == 4


@pytest.mark.slow
def test_a_policy_that_crashes_its_process_leaves_the_next_episode_a_fresh_one(tmp_path: Path, modules: Path) -> None:
    flaky = write_module(
        modules,
        "flaky_policy",
        """
        import os
        from leaderboard.sandbox.seeds import policy_seed

        def make(env):
            return Flaky(env.possible_agents)

        class Flaky(Hold):
            def reset(self, seed=None):
                if seed == policy_seed(0, "flaky_policy:make"):  # the episode of env seed 0
                    os._exit(9)
        """,
    )
    specs = [EpisodeSpec("tracking", f"{flaky}:make", seed=s, steps=STEPS) for s in (0, 1, 2)]
    result = run_sweep(specs, ResultStore(tmp_path / "r.jsonl"), workers=1, progress=False, report=lambda _: None)
    assert [r["seed"] for r in result.records] == [1, 2]
    assert "ended during reset() (exit code 9)" in result.failures[0].message


def test_actions_that_are_complex_ragged_or_strings_are_refused_naming_the_agent() -> None:
    agents = ["agent_0", "agent_1"]
    good = np.full(5, 0.5)
    for bad, why in [
        (np.full(5, 0.5 + 1j), "complex"),
        ([0.1, [0.2, 0.3], 0, 0, 0], "not 5 real numbers"),
        (["a"] * 5, "not 5 real numbers"),
        (np.full(6, 0.5), "shape"),
        (np.full(5, np.nan), "outside the action space"),
    ]:
        with pytest.raises(PolicyError, match=f"action of agent_1 .*{why}"):
            check_actions({"agent_0": good, "agent_1": bad}, agents, "p")
