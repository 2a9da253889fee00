"""Sweeps: identical records for any number of workers, resume, failures, the Ray backend."""

from __future__ import annotations

import sys
import types
from pathlib import Path
from typing import Any

import pytest

from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.execution.parallel import run_sweep
from leaderboard.storage.store import ResultStore
from leaderboard.studies.sweeps import SweepConfig, build_plan

REPO = Path(__file__).resolve().parents[2]
SPECS = build_plan(
    "run",
    SweepConfig(
        scenarios=("tracking", "multi_goal"), policies=("apf", "spin"), policies_explicit=True, seeds=(0, 1), steps=20
    ),
).specs


def _comparable(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Records without their timings and the checkout's revision, the only fields that may differ.

    The revision is read once per process, and a commit between the two runs changes it.
    """
    return [{k: v for k, v in r.items() if k not in ("timing", "git_revision")} for r in records]


def _sweep(path: Path, specs: list[EpisodeSpec] = SPECS, **kwargs: Any) -> Any:
    return run_sweep(specs, ResultStore(path / "results.jsonl"), progress=False, report=lambda _: None, **kwargs)


@pytest.mark.slow
def test_workers_1_and_2_give_identical_records(tmp_path: Path) -> None:
    one = _sweep(tmp_path / "one", workers=1)
    two = _sweep(tmp_path / "two", workers=2)
    assert len(one.records) == len(SPECS) == 8
    assert _comparable(one.records) == _comparable(two.records)
    assert not one.failures and not two.failures
    # Records come back in spec order whatever order the workers finished in.
    assert [(r["scenario"], r["policy"], r["seed"]) for r in two.records] == [
        (s.scenario, s.policy, s.seed) for s in SPECS
    ]


@pytest.mark.slow
def test_rerun_skips_finished_episodes_and_reruns_a_corrupt_line(tmp_path: Path) -> None:
    first = _sweep(tmp_path, SPECS[:3])
    path = tmp_path / "results.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    lines[1] = '{"scenario": "tracking", "policy": "ap\n'  # a record damaged on disk
    path.write_text("".join(lines))
    messages: list[str] = []
    second = run_sweep(SPECS, ResultStore(path), progress=False, report=messages.append)
    assert second.corrupt_lines == [2]
    assert any("lines [2] are corrupt" in m for m in messages)
    assert second.reused == 2  # the damaged episode was run again
    assert _comparable(second.records[:3]) == _comparable(first.records)
    assert _comparable(second.records) == _comparable(_sweep(tmp_path / "fresh").records)
    assert '"policy": "ap\n' in path.read_text()  # reported, and left in place rather than silently dropped


@pytest.mark.slow
def test_a_broken_third_party_policy_fails_only_its_own_cells(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(REPO))
    specs = [
        EpisodeSpec("tracking", p, seed=0, steps=10)
        for p in (
            "apf",
            "no_such_module_xyz:make",
            "tests.leaderboard.thirdparty_policy:make_bad_policy",
            "tests.leaderboard.thirdparty_policy:make_broken_policy",
            "tests.leaderboard.thirdparty_policy:make_policy",
        )
    ]
    messages: list[str] = []
    result = run_sweep(specs, ResultStore(tmp_path / "r.jsonl"), workers=2, progress=False, report=messages.append)
    assert [r["policy"] for r in result.records] == ["apf", "tests.leaderboard.thirdparty_policy:make_policy"]
    errors = {f.spec.policy: f.message for f in result.failures}
    assert "cannot import" in errors["no_such_module_xyz:make"]
    assert "outside the action space" in errors["tests.leaderboard.thirdparty_policy:make_bad_policy"]
    assert "broken on purpose" in errors["tests.leaderboard.thirdparty_policy:make_broken_policy"]
    assert len(messages) == 3
    assert len(ResultStore(tmp_path / "r.jsonl").load()) == 2  # failures are not recorded: a rerun retries them


class _FakeRay(types.ModuleType):
    """The part of Ray's API the backend uses, with Ray's semantics: tasks are refs, results come via get/wait."""

    def __init__(self) -> None:
        super().__init__("ray")
        self.initialized = False
        self.calls: list[str] = []

    def is_initialized(self) -> bool:
        return self.initialized

    def init(self, address: str | None = None, **kwargs: Any) -> None:
        self.calls.append(f"init({address})")
        self.initialized = True

    def shutdown(self) -> None:
        self.calls.append("shutdown")
        self.initialized = False

    def remote(self, **options: Any) -> Any:
        def wrap(fn: Any) -> Any:
            return types.SimpleNamespace(remote=lambda *a: ("ref", fn, a))

        return wrap

    def wait(self, refs: list[Any], num_returns: int = 1) -> tuple[list[Any], list[Any]]:
        order = list(reversed(refs))  # finish in another order than submitted
        return order[:num_returns], order[num_returns:]

    def get(self, ref: Any) -> Any:
        _, fn, args = ref
        return fn(*args)


@pytest.mark.slow
def test_ray_backend_with_a_fake_ray_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    via_ray = _sweep(tmp_path / "ray", backend="ray", address="ray://head:10001")
    assert fake.calls == ["init(ray://head:10001)", "shutdown"]
    assert _comparable(via_ray.records) == _comparable(_sweep(tmp_path / "local").records)


def test_ray_backend_without_ray_names_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the ray extra were not installed
    with pytest.raises(RuntimeError, match=r"pip install 'spin-bench\[ray\]'"):
        _sweep(tmp_path, SPECS[:1], backend="ray")


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray runtime at a time, on one worker
def test_ray_backend_on_a_local_cluster(ray_runtime, tmp_path: Path) -> None:
    specs = SPECS[:4]
    via_ray = _sweep(tmp_path / "ray", specs, backend="ray", workers=1)
    assert _comparable(via_ray.records) == _comparable(_sweep(tmp_path / "local", specs).records)


def test_bad_backend_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="expected 'process' or 'ray'"):
        _sweep(tmp_path, backend="dask")
