"""``spin-leaderboard verify``: fresh OS seeds, written only after scoring, and flags on tuned policies."""

from __future__ import annotations

import csv
import importlib
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from leaderboard.cli import main
from leaderboard.storage.store import ResultStore
from leaderboard.studies import verify

HERE = Path(__file__).resolve().parent


@pytest.fixture(autouse=True)
def _keep_sys_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "path", list(sys.path))  # main() puts the cwd on sys.path


def test_fresh_seeds_come_from_the_os_and_avoid_the_public_ones() -> None:
    first, second = verify.draw_fresh_seeds(40, exclude=range(5)), verify.draw_fresh_seeds(40, exclude=range(5))
    low, high = verify.FRESH_SEED_RANGE
    assert len(set(first)) == 40 and all(low <= s < high for s in first)
    assert first != second  # 40 draws from 2^31 values repeat with probability ~0
    assert verify.draw_fresh_seeds(3, exclude=[low + i for i in range(10)])  # exclusions are skipped, not fatal


@pytest.mark.slow
def test_the_fresh_seeds_reach_the_disk_only_after_every_episode_is_scored(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The policy itself looks for its seed in the output at every reset, in its own process.
    (tmp_path / "tuned_policy.py").write_text((HERE / "tuned_policy.py").read_text())
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    watcher = importlib.import_module("tuned_policy").SeedWatchingPolicy
    (tmp_path / "probe").mkdir()
    (tmp_path / "probe" / "fresh_seeds.json").write_text('{"seeds": [1234567]}')
    monkeypatch.setenv("SPIN_VERIFY_WATCH", str(tmp_path / "probe"))
    with pytest.raises(RuntimeError, match="the fresh seeds are already on disk in .*fresh_seeds.json"):
        watcher.__new__(watcher).reset(7)  # the check itself works (no env needed before it)
    out = tmp_path / "out"
    monkeypatch.setenv("SPIN_VERIFY_WATCH", str(out))
    cfg = verify.VerifyConfig(
        "tuned_policy:make_watching_policy", scenarios=("tracking",), steps=8, public_seeds=(0, 1)
    )
    verdict = verify.run_verify(replace(cfg, fresh=3), out, report=lambda _: None)
    assert verdict.failures == []
    assert json.loads((out / "fresh_seeds.json").read_text())["seeds"] == verdict.fresh_seeds
    assert sorted(r["seed"] for r in ResultStore(out / "fresh_results.jsonl").load()) == sorted(verdict.fresh_seeds)
    assert sorted(r["seed"] for r in ResultStore(out / "public" / "results.jsonl").load()) == [0, 1]
    assert not set(verdict.fresh_seeds) & {0, 1}
    (row,) = verdict.rows
    assert (row["public_seeds"], row["fresh_seeds"]) == (2, 3)
    assert row["fresh_iqm_ci_low"] <= row["fresh_iqm"] <= row["fresh_iqm_ci_high"]


@pytest.mark.slow
def test_a_policy_tuned_to_the_public_seeds_is_flagged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "tuned_policy.py").write_text((HERE / "tuned_policy.py").read_text())
    monkeypatch.chdir(tmp_path)
    args = ["--scenarios", "tracking", "--steps", "25", "--public-seeds", "3", "--seeds", "5", "--no-progress"]
    assert main(["verify", "--policy", "tuned_policy:make_policy", *args, "--out", "tuned"]) == 0
    out = capsys.readouterr().out
    assert "1 of 1 cells flagged (1 better on the public seeds than on fresh ones" in out
    (row,) = _csv_rows(tmp_path / "tuned" / "verify.csv")
    assert row["flagged"] == "True" and row["side"] == "better"
    assert float(row["public_iqm"]) < float(row["expected_low"])  # a distance: lower is better
    manifest = json.loads((tmp_path / "tuned" / "study.json").read_text())
    assert manifest["study"] == "verify" and manifest["policy"] == "tuned_policy:make_policy"


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _records(scenario: str, finals: list[float], seed0: int = 0) -> list[dict[str, Any]]:
    base = {"scenario": scenario, "policy": "apf", "coupling": None, "variant": None}
    cell = {"n_agents": 10, "steps": 120, "noise_sigma": 0.0, "dropout_rate": 0.0}
    return [{**base, **cell, "seed": seed0 + i, "final": f} for i, f in enumerate(finals)]


@pytest.mark.parametrize(
    ("scenario", "public", "side"),
    [
        ("tracking", [1.0, 1.1, 0.9], "better"),  # a distance: lower is better
        ("tracking", [30.0, 31.0, 29.0], "worse"),
        ("coverage", [0.99, 0.98, 0.97], "better"),  # an entropy: higher is better
        ("tracking", [10.0, 10.5, 9.5], ""),
    ],
)
def test_compare_flags_in_the_direction_of_the_metric(scenario: str, public: list[float], side: str) -> None:
    scale = 10.0 if scenario == "tracking" else 0.5
    fresh = [scale * (1 + 0.02 * k) for k in range(-5, 6)]
    (row,) = verify.compare(_records(scenario, public), _records(scenario, fresh, 1000))
    assert row["side"] == side and row["flagged"] == bool(side)
    assert row["expected_low"] <= row["fresh_iqm_ci_low"] and row["fresh_iqm_ci_high"] <= row["expected_high"]


@pytest.mark.slow
def test_public_results_are_read_from_a_results_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    quick = ["--scenarios", "tracking", "--steps", "8", "--no-progress"]
    assert (
        main(["run", "--policies", "apf", "--seeds", "2", "--no-figures", "--out", str(tmp_path / "pub"), *quick]) == 0
    )
    capsys.readouterr()
    verify_apf = ["verify", "--policy", "apf", "--public", str(tmp_path / "pub"), "--seeds", "3", *quick]
    assert main([*verify_apf, "--public-seeds", "2", "--out", str(tmp_path / "v")]) == 0
    assert "| tracking | APF | 10 |" in capsys.readouterr().out
    assert not (tmp_path / "v" / "public").exists()  # nothing was rerun on the public seeds
    code = main(["verify", "--policy", "cbba", "--public", str(tmp_path / "pub"), "--out", str(tmp_path / "w"), *quick])
    assert code == 2 and "holds no episode of policy 'cbba'" in capsys.readouterr().err
