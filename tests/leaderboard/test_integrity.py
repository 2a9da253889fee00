"""Resume integrity: fingerprinted records, validated reuse, conflicting duplicates, hostile checkpoints,
and a worker pool that outlives its workers."""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

import pytest
import torch

from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.execution.parallel import SweepResult, run_sweep
from leaderboard.execution.workers import WorkerPool
from leaderboard.storage.store import ResultStore
from mappo_training.checkpoint import load_checkpoint, save_checkpoint
from mappo_training.policy import shipped_checkpoint

STEPS = 4

GREEDY = """
import numpy as np
from {helper} import GAIN

class Greedy:
    def __init__(self, agents):
        self.agents = agents
    def reset(self, seed=None):
        pass
    def act(self, observations):
        out = {{}}
        for agent in self.agents:
            u = np.clip(GAIN * np.asarray(observations[agent][4:6], float), -1, 1)
            out[agent] = np.array([0, max(-u[0], 0), max(u[0], 0), max(-u[1], 0), max(u[1], 0)], np.float32)
        return out

def make(env):
    return Greedy(env.possible_agents)
"""


def comparable(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != "timing"} for r in records]


def sweep(store: ResultStore, specs: list[EpisodeSpec], messages: list[str] | None = None, **kw: Any) -> SweepResult:
    report = messages.append if messages is not None else (lambda _: None)
    return run_sweep(specs, store, workers=1, progress=False, report=report, **kw)


# ----------------------------------------------------------------------------- 5. fingerprints


@pytest.mark.slow
def test_an_edited_policy_module_or_helper_is_run_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "gains.py").write_text("GAIN = 0.1\n")
    (tmp_path / "edited_policy.py").write_text(GREEDY.format(helper="gains"))
    store, spec = ResultStore(tmp_path / "results.jsonl"), EpisodeSpec("tracking", "edited_policy:make", steps=STEPS)
    first = sweep(store, [spec])
    assert first.records[0]["fingerprint"].startswith("source sha256:")
    again = sweep(store, [spec])
    assert again.reused == 1 and comparable(again.records) == comparable(first.records)
    time.sleep(0.01)
    (tmp_path / "gains.py").write_text("GAIN = 0.9\n")  # the local helper it imports changed
    messages: list[str] = []
    edited = sweep(store, [spec], messages)
    assert edited.reused == 0 and edited.outdated == 1
    assert edited.records[0]["fingerprint"] != first.records[0]["fingerprint"]
    assert edited.records[0]["final"] != first.records[0]["final"]
    assert any("made by another version of it" in m for m in messages)
    assert sweep(store, [spec]).reused == 1  # and the new record is reused in turn


@pytest.mark.slow
def test_a_retrained_checkpoint_is_run_again_and_an_old_version_is_not_reused(tmp_path: Path) -> None:
    folder = tmp_path / "ckpt"
    folder.mkdir()
    path = folder / "tracking.pt"
    shutil.copyfile(shipped_checkpoint("tracking"), path)
    spec = EpisodeSpec(
        "tracking", "mappo", steps=STEPS, variant=f"checkpoints={folder}", policy_options=(("checkpoint", str(path)),)
    )
    apf = EpisodeSpec("tracking", "apf", steps=STEPS)
    store = ResultStore(tmp_path / "results.jsonl")
    first = sweep(store, [spec, apf])
    assert "checkpoint sha256:" in first.records[0]["fingerprint"]
    assert sweep(store, [spec, apf]).reused == 2
    payload = load_checkpoint(path)
    save_checkpoint({**payload, "actor": {k: v * 0.5 for k, v in payload["actor"].items()}}, path)  # "retrained"
    retrained = sweep(store, [spec, apf])
    assert retrained.reused == 1 and retrained.outdated == 1  # APF reused, MAPPO run again
    assert retrained.records[0]["fingerprint"] != first.records[0]["fingerprint"]
    # A record made by another spin-bench version is not reused either.
    records = [json.loads(line) for line in store.path.read_text().splitlines()]
    old = [{**r, "fingerprint": "spin-bench 0.0.1"} for r in records if r["policy"] == "apf"]
    store.path.write_text("".join(json.dumps(r) + "\n" for r in old))
    assert sweep(store, [apf]).outdated == 1


def test_a_checkpoint_that_would_run_code_fails_its_cells_only(tmp_path: Path) -> None:
    marker = tmp_path / "code_ran"

    class Evil:
        def __reduce__(self) -> tuple[Any, ...]:
            return (os.makedirs, (str(marker),))

    folder = tmp_path / "ckpt"
    folder.mkdir()
    torch.save({**load_checkpoint(shipped_checkpoint("tracking")), "eval": Evil()}, folder / "tracking.pt")
    specs = [
        EpisodeSpec(
            "tracking",
            "mappo",
            steps=STEPS,
            variant=f"checkpoints={folder}",
            policy_options=(("checkpoint", str(folder / "tracking.pt")),),
        ),
        EpisodeSpec("tracking", "apf", steps=STEPS),
    ]
    result = sweep(ResultStore(tmp_path / "results.jsonl"), specs)
    assert [r["policy"] for r in result.records] == ["apf"]
    assert "was refused: it refers to the Python object" in result.failures[0].message
    assert not marker.exists()


# ----------------------------------------------------------------------------- 6. validated reuse


def test_invalid_stored_records_are_run_again_and_reported(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "results.jsonl")
    specs = [EpisodeSpec("multi_goal", "apf", seed=s, steps=STEPS) for s in range(5)]
    first = sweep(store, specs)
    damaged = []
    for record, change in zip(
        first.records, [{"final": None}, {"final": math.nan}, {"p90": "abc"}, {"final": True}, {}], strict=True
    ):
        damaged.append({**record, **change})
    del damaged[4]["lloyd_cost"]  # a missing metric
    store.path.write_text("".join(json.dumps(r) + "\n" for r in damaged))
    messages: list[str] = []
    again = sweep(store, specs, messages)
    assert again.invalid == 5 and again.reused == 0
    assert comparable(again.records) == comparable(first.records)
    warning = next(m for m in messages if "invalid record(s) are run again" in m)
    assert "final=None" in warning and "final=nan" in warning and "p90='abc'" in warning


def test_traces_are_required_only_where_the_study_needs_them(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "results.jsonl")
    spec = EpisodeSpec("tracking", "apf", steps=STEPS)
    record = sweep(store, [spec]).records[0]
    record["traces"]["task"] = record["traces"]["task"][:2]
    store.path.write_text(json.dumps(record) + "\n")
    assert sweep(store, [spec]).reused == 1
    assert sweep(store, [spec], need_traces=True).invalid == 1


def test_conflicting_duplicates_are_reported_and_the_last_is_used(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "results.jsonl")
    spec = EpisodeSpec("tracking", "apf", steps=STEPS)
    record = sweep(store, [spec]).records[0]
    store.append({**record, "timing": {"wall_s": 9.0}})  # differs only in timing: no conflict
    assert sweep(store, [spec]).conflicts == 0
    store.append({**record, "final": record["final"] + 1.0})
    messages: list[str] = []
    again = sweep(store, [spec], messages)
    assert again.conflicts == 1 and again.records[0]["final"] == record["final"] + 1.0
    assert any("conflicting records: lines 1, 2, 3 (final differ); line 3 is used" in m for m in messages)


# ----------------------------------------------------------------------------- 4. the pool recovers


def _task(kind: str) -> tuple[str, Any]:
    if kind == "exit":
        os._exit(3)
    if kind == "hang":
        time.sleep(3600)
    if kind == "system_exit":
        raise SystemExit(2)
    return "ok", os.getpid()


@pytest.mark.slow
def test_the_worker_pool_replaces_dead_and_hung_workers() -> None:
    kinds = ["exit", "ok", "hang", "system_exit", "ok", "exit", "ok", "ok"]
    results: dict[int, tuple[str, Any]] = {}
    with WorkerPool(2, _task, timeout=1.0) as pool:
        for i, kind in enumerate(kinds):
            pool.submit(i, kind)
        while pool.pending:
            ready = wait(pool.waitables(), timeout=pool.next_timeout())
            results.update(pool.collect(ready))
    assert "died (exit code 3)" in results[0][1] and "died (exit code 3)" in results[5][1]
    assert "did not finish within the episode timeout of 1 s" in results[2][1]
    assert results[3] == ("error", "SystemExit: 2")
    assert all(results[i][0] == "ok" for i in (1, 4, 6, 7))
