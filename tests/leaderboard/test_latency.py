"""``spin-leaderboard latency``: per-step timings after warm-up, traced memory and controller state."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from leaderboard.cli import main
from leaderboard.studies import latency


class _Holder:
    __slots__ = ("array", "extra")

    def __init__(self) -> None:
        self.array = np.zeros(10, dtype=np.float32)  # 40 bytes
        self.extra = {"a": np.zeros((2, 3))}  # 48 bytes


class _Policy:
    def __init__(self) -> None:
        shared = np.zeros(100)  # 800 bytes, reachable twice but counted once
        self.weights = [shared, shared, (_Holder(), "text", 3.0)]
        self.module = np  # code, not state
        self.none = None


def test_state_bytes_counts_each_reachable_array_once() -> None:
    assert latency.state_bytes(_Policy()) == 800 + 40 + 48
    assert latency.state_bytes(object()) == 0


@pytest.mark.slow
def test_a_cell_keeps_only_the_steps_after_warm_up_and_traces_the_controller() -> None:
    cfg = latency.LatencyConfig(trials=2, steps=7, warmup=3)
    row, trials = latency.measure(latency.Cell("tracking", "apf", 10, 7), cfg)
    assert row["samples"] == 2 * (7 - 3) and [len(t["wall_ms"]) for t in trials] == [4, 4]
    assert [t["seed"] for t in trials] == [0, 1]
    assert 0 < row["p50_ms"] <= row["p99_ms"]
    assert row["p50_ms"] == pytest.approx(np.percentile([w for t in trials for w in t["wall_ms"]], 50))
    assert row["p50_cpu_ms"] > 0
    # APF allocates NumPy arrays every step, and the episode's peak holds them and the policy.
    assert 0 < row["peak_memory_bytes"] <= row["episode_peak_memory_bytes"]
    assert row["state_bytes"] >= 0 and row["label"] == "APF"


@pytest.mark.slow
def test_the_cli_writes_the_csv_with_the_named_columns_and_runs_mappo_at_other_sizes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["latency", "--scenarios", "tracking", "--n", "6", "--trials", "1", "--steps", "5", "--warmup", "1"]
    code = main([*args, "--policies", "cbba", "--out", str(tmp_path)])
    assert code == 0
    printed = capsys.readouterr()
    assert "| tracking | CBBA | 6 |" in printed.out
    with (tmp_path / "latency.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0])[:6] == ["method", "scenario", "n_agents", "p50_ms", "p99_ms", "peak_memory_bytes"]
    assert (rows[0]["method"], rows[0]["scenario"], rows[0]["n_agents"], rows[0]["samples"]) == (
        "cbba",
        "tracking",
        "6",
        "4",
    )
    for name in ("latency.md", "latency.png", "results.jsonl", "study.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert json.loads((tmp_path / "study.json").read_text())["study"] == "latency"
    # The default policies include MAPPO here: its shipped checkpoints run at any N (at N = 6,
    # below the range they were validated on, with a warning).
    default = main([*args, "--no-figures", "--no-progress", "--out", str(tmp_path / "default")])
    assert default == 0
    with (tmp_path / "default" / "latency.csv").open(newline="") as handle:
        assert "mappo" in {r["method"] for r in csv.DictReader(handle)}


@pytest.mark.slow
def test_a_swarm_beyond_the_default_arena_runs_in_a_larger_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["latency", "--policies", "apf", "--scenarios", "tracking", "--n", "300", "--trials", "1", "--steps", "3"]
    args += ["--warmup", "1", "--no-figures", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "small")]) == 1  # 300 agents do not fit 100 x 100 at the start
    assert "n_agents=300 is invalid" in capsys.readouterr().err
    assert main([*args, "--arena-size", "150", "--out", str(tmp_path / "large")]) == 0
    with (tmp_path / "large" / "latency.csv").open(newline="") as handle:
        (row,) = csv.DictReader(handle)
    assert (row["n_agents"], row["arena_size"]) == ("300", "150.0")


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"warmup": 5, "steps": 5}, "warmup=5 is invalid"),
        ({"trials": 0}, "trials=0 is invalid"),
        ({"arena_size": -1.0}, "arena_size=-1.0 is invalid"),
    ],
)
def test_bad_protocols_name_the_parameter(overrides: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        latency.LatencyConfig(**overrides)


@pytest.mark.slow
def test_a_policy_that_breaks_fails_its_cell_and_exits_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "path", list(sys.path))  # main() puts the cwd on sys.path
    (tmp_path / "my_policies.py").write_text((Path(__file__).parent / "thirdparty_policy.py").read_text())
    monkeypatch.chdir(tmp_path)
    args = ["latency", "--scenarios", "tracking", "--trials", "1", "--steps", "3", "--warmup", "0", "--no-figures"]
    assert main([*args, "--policies", "apf", "my_policies:make_broken_policy", "--out", "out"]) == 1
    assert "broken on purpose" in capsys.readouterr().err
    with (tmp_path / "out" / "latency.csv").open(newline="") as handle:
        assert [r["method"] for r in csv.DictReader(handle)] == ["apf"]  # the other cell completed
