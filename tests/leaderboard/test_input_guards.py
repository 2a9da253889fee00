"""The leaderboard's input guards, each from the rejecting side with its exact message.

Every metric, statistic and file format the leaderboard reads refuses a wrong shape, a NaN or
an inf, or a wrong type, naming the input; a guard removed would let the bad value through to
a table. One step inside each guard passes.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from leaderboard import stats
from leaderboard.evaluation import episode_metrics as E
from leaderboard.evaluation import metrics as M
from leaderboard.evaluation import safety
from leaderboard.evaluation.starts import load_starts
from leaderboard.sandbox import wire
from leaderboard.storage import files
from leaderboard.storage.store import ResultStore

NAN_TRAJECTORY = np.array([[[0.0, 0.0]], [[np.nan, 1.0]]])  # (T + 1 = 2, N = 1, 2)
INF_TRAJECTORY = np.array([[[0.0, 0.0]], [[1.0, np.inf]]])

GUARDS: list[tuple[str, Callable[[], Any], type[Exception], str]] = [
    # episode metrics
    ("actions 1-D", lambda: E.action_as_distribution(np.ones(3)), ValueError,
     "actions must have shape (N, K) with K >= 1, got shape (3,)"),
    ("actions K = 0", lambda: E.action_as_distribution(np.ones((2, 0))), ValueError,
     "actions must have shape (N, K) with K >= 1, got shape (2, 0)"),
    ("distributions NaN", lambda: E.per_agent_policy_entropy([[0.5, np.nan]]), ValueError,
     "distributions must be finite, got NaN or inf"),
    ("path NaN", lambda: E.path_length(NAN_TRAJECTORY), ValueError, "trajectory must be finite, got NaN or inf"),
    ("path inf", lambda: E.path_length(INF_TRAJECTORY), ValueError, "trajectory must be finite, got NaN or inf"),
    ("distances inf", lambda: E.p90_and_mad([1.0, np.inf]), ValueError, "distances must be finite, got NaN or inf"),
    ("trace 2-D", lambda: E.steps_to_fraction(np.ones((2, 2))), ValueError,
     "trace must have shape (T + 1,) with T >= 0, got shape (2, 2)"),
    ("trace empty", lambda: E.steps_to_fraction([]), ValueError,
     "trace must have shape (T + 1,) with T >= 0, got shape (0,)"),
    ("trace NaN", lambda: E.steps_to_fraction([1.0, np.nan]), ValueError, "trace must be finite, got NaN or inf"),
    # state metrics
    ("positions NaN", lambda: M.min_pairwise_distance([[0.0, 0.0], [np.nan, 1.0]]), ValueError,
     "positions must be finite, got NaN or inf"),
    ("goals inf", lambda: M.goal_balance([[0.0, 0.0]], [[np.inf, 0.0]]), ValueError,
     "goals must be finite, got NaN or inf"),
    ("series shapes", lambda: M.task_metric_series("tracking", np.zeros((3, 4, 2)), np.zeros((2, 1, 2))), ValueError,
     "positions and targets must have shapes (T, N, 2) and (T, M, 2) with T, N, M >= 1, got (3, 4, 2) and (2, 1, 2)"),
    ("series no agents", lambda: M.task_metric_series("tracking", np.zeros((3, 0, 2)), np.zeros((3, 1, 2))), ValueError,
     "positions and targets must have shapes (T, N, 2) and (T, M, 2) with T, N, M >= 1, got (3, 0, 2) and (3, 1, 2)"),
    ("series NaN target", lambda: M.task_metric_series("tracking", np.zeros((1, 2, 2)), np.full((1, 1, 2), np.nan)),
     ValueError, "positions and targets must be finite, got NaN or inf"),
    # safety
    ("overlaps NaN", lambda: safety.overlap_events(NAN_TRAJECTORY), ValueError, "trajectory must be finite, got NaN or inf"),
    ("walls inf", lambda: safety.wall_contacts(INF_TRAJECTORY), ValueError, "trajectory must be finite, got NaN or inf"),
    # statistics
    ("iqm NaN", lambda: stats.iqm([1.0, np.nan]), ValueError, "scores must be finite, got NaN or inf"),
    ("poi inf", lambda: stats.probability_of_improvement([1.0, np.inf], [1.0, 2.0]), ValueError,
     "scores_x must be finite, got NaN or inf"),
    ("poi tasks 2-D", lambda: stats.probability_of_improvement_tasks([np.ones((2, 2))], [np.ones(2)]), ValueError,
     "tasks_x[0] must be a 1-D array of runs, got shape (2, 2)"),
    ("poi task counts", lambda: stats.probability_of_improvement_tasks([np.ones(2)], [np.ones(2), np.ones(2)]),
     ValueError, "tasks_x and tasks_y must hold the same tasks, got 1 and 2"),
    ("poi no tasks", lambda: stats.probability_of_improvement_tasks([], []), ValueError,
     "tasks_x must hold at least one task, got none"),
    # storage
    ("bytes", lambda: files.atomic_write_bytes("unused.bin", "text"), TypeError, "data must be bytes, got str"),
    ("text", lambda: files.atomic_write_text("unused.txt", b"bytes"), TypeError, "text must be str, got bytes"),
    ("record list", lambda: ResultStore("unused.jsonl").append([("a", 1)]), TypeError, "record must be a mapping, got list"),
    ("record keys", lambda: ResultStore("unused.jsonl").append({"a": 1, 2: "b"}), TypeError,
     "record keys must be strings, got [2]"),
    # the policy host's replies
    ("wire header", lambda: wire.unpack(len(b"[]").to_bytes(4, "little") + b"[]"), ValueError,
     "the header is not a JSON object with an 'arrays' list"),
    ("wire arrays", lambda: wire.unpack(len(b'{"arrays": 1}').to_bytes(4, "little") + b'{"arrays": 1}'), ValueError,
     "the header is not a JSON object with an 'arrays' list"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "call", "error", "message"), GUARDS, ids=[g[0] for g in GUARDS])
def test_a_bad_input_is_refused_naming_it(
    case: str,
    call: Callable[[], Any],
    error: type[Exception],
    message: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)  # the storage cases must never write, but if they did it would be here
    with pytest.raises(error, match=f"^{re.escape(message)}$"):
        call()
    assert list(tmp_path.iterdir()) == []


def test_one_step_inside_each_guard_passes(tmp_path: Path) -> None:
    one_step = np.array([[[0.0, 0.0]], [[3.0, 4.0]]])
    assert E.path_length(one_step) == 5.0
    assert E.steps_to_fraction([7.0]) == 0  # T = 0: the shortest trace
    assert E.action_as_distribution(np.ones((2, 1))).tolist() == [[1.0], [1.0]]  # K = 1
    assert safety.overlap_events(np.zeros((2, 1, 2))) == 0
    assert stats.probability_of_improvement_tasks([np.ones(1)], [np.zeros(1)], reps=10).point == 1.0
    wire_ok = wire.pack({"x": 1})
    assert wire.unpack(wire_ok) == ({"x": 1}, {})
    store = ResultStore(tmp_path / "r.jsonl")
    store.append({"a": np.float64(1.5)})
    assert [json.loads(line) for line in (tmp_path / "r.jsonl").read_text().splitlines()] == [{"a": 1.5}]


PAPER_FILE = Path(__file__).resolve().parents[2] / "leaderboard" / "data" / "paper_starts_n10.npz"


def _trials(*keys: str) -> dict[str, np.ndarray]:
    """The packaged paper starts' arrays of ``keys`` (e.g. ``"tracking_trial0"``): a valid set to spoil."""
    with np.load(PAPER_FILE) as data:
        return {k: data[k] for k in data.files if k.startswith(keys)}


def _refused(tmp_path: Path, arrays: dict[str, np.ndarray]) -> str:
    path = tmp_path / "starts.npz"
    np.savez(path, **arrays)
    with pytest.raises(ValueError) as refused:
        load_starts(path)
    return str(refused.value).removeprefix(f"file {str(path)!r}: ")


def test_a_start_set_that_is_not_an_archive_or_holds_nothing_is_refused(tmp_path: Path) -> None:
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(ValueError, match=re.escape("cannot read it as an .npz archive of numbers (a single array")):
        load_starts(single)
    layout = "'<scenario>_trial<k>_positions0' (N, 2) and '<scenario>_trial<k>_targets' (T + 1, M, 2)"
    assert _refused(tmp_path, {}) == f"holds no arrays: expected {layout}"


def test_a_start_set_with_a_spoilt_trial_is_refused_naming_the_key(tmp_path: Path) -> None:
    good = _trials("tracking_trial0_", "tracking_trial1_")
    assert len(load_starts(_save(tmp_path / "good.npz", good)).starts) == 2  # the unspoilt set loads
    nan = {**good, "tracking_trial1_positions0": np.full_like(good["tracking_trial1_positions0"], np.nan)}
    assert _refused(tmp_path, nan) == "key 'tracking_trial1_positions0' holds NaN or inf"
    missing = {k: v for k, v in good.items() if k != "tracking_trial1_targets"}
    assert _refused(tmp_path, missing) == (
        "key 'tracking_trial1_targets' is missing (every trial needs positions0 and targets)"
    )
    gap = {k.replace("trial1", "trial2"): v for k, v in good.items()}
    assert _refused(tmp_path, gap) == "tracking has trials [0, 2]: expected 0 … K − 1 with none missing"
    by_id = {k.replace("tracking", "spin/Tracking-v0", 1): v for k, v in good.items()}
    refused = _refused(tmp_path, by_id)
    assert re.fullmatch(
        r"key 'spin/Tracking-v0_trial0_\w+' names scenario 'spin/Tracking-v0': expected its short name 'tracking'",
        refused,
    ), refused


def test_starts_of_two_sizes_in_one_set_are_refused(tmp_path: Path) -> None:
    good = _trials("tracking_trial0_", "tracking_trial1_")
    shorter = {**good, "tracking_trial1_targets": good["tracking_trial1_targets"][:50]}
    assert _refused(tmp_path, shorter) == (
        "tracking_trial1 has N = 10, T = 49, but tracking_trial0 has N = 10, T = 120: a set has one N and T"
    )


def _save(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    np.savez(path, **arrays)
    return path
