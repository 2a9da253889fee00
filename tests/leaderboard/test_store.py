"""The results file, resume keys, atomic writes, summaries and the paper tables."""

from __future__ import annotations

import math
import os
import threading
from pathlib import Path

import numpy as np
import pytest

from leaderboard.reports.table_files import (
    format_csv_table,
    format_markdown_table,
    load_paper_table,
    summarize,
    write_table,
)
from leaderboard.storage import files as _io
from leaderboard.storage import store as store_module
from leaderboard.storage.files import atomic_write_text
from leaderboard.storage.store import CorruptRecordError, ResultStore, episode_key


def record(seed: int = 0, **extra: object) -> dict:
    base = {"scenario": "tracking", "policy": "spin", "n_agents": 10, "seed": seed, "steps": 120}
    return {**base, **extra}


# ----------------------------------------------------------------------------- append / load


def test_append_load_roundtrip(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "runs" / "results.jsonl")
    assert store.load() == []
    rows = [
        record(0, final=np.float64(4.5), balance=np.array([3, 3, 4]), n=np.int64(7), ok=np.True_),
        record(1, final=1.25, min_distance=math.inf, note="line\nbreak"),
    ]
    for r in rows:
        store.append(r)
    loaded = store.load()
    assert loaded[0] == {**record(0), "final": 4.5, "balance": [3, 3, 4], "n": 7, "ok": True}
    assert loaded[1] == rows[1]
    assert store.path.read_text().count("\n") == 2  # one line per record, newline escaped
    with pytest.raises(TypeError, match="JSON-serialisable"):
        store.append(record(2, bad=object()))
    with pytest.raises(TypeError, match="keys must be strings"):
        store.append({1: "x"})
    assert len(store.load()) == 2  # a failed append writes nothing


def test_corrupt_line_is_reported_with_its_number(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "results.jsonl")
    store.append(record(0))
    with open(store.path, "a") as f:
        f.write('{"scenario": "tracking", "pol\n[1, 2]\n\n')
    store.append(record(1))
    with pytest.raises(CorruptRecordError, match=r"results\.jsonl:2: corrupt record") as err:
        store.load()
    assert err.value.line_number == 2
    with pytest.warns(UserWarning, match=r"corrupt lines \[2, 3\]"):
        records, bad = store.load(strict=False)
    assert [r["seed"] for r in records] == [0, 1]
    assert bad == [2, 3]  # invalid JSON, then a JSON array; the blank line 4 is ignored


def test_torn_last_line_is_reported_and_fenced_off(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "results.jsonl")
    store.append(record(0))
    with open(store.path, "ab") as f:
        f.write(b'{"scenario": "tracking", "seed": 1')  # a write cut off by a crash
    with pytest.raises(CorruptRecordError, match="no newline") as err:
        store.load()
    assert err.value.line_number == 2
    store.append(record(2))  # starts on a fresh line, so it survives intact
    with pytest.warns(UserWarning):
        result = store.load(strict=False)
    assert [r["seed"] for r in result.records] == [0, 2]
    assert result.bad_lines == [2]


def test_concurrent_appends_do_not_interleave(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "results.jsonl")

    def worker(offset: int) -> None:
        for k in range(25):
            store.append(record(offset + k, payload="x" * 300))

    threads = [threading.Thread(target=worker, args=(100 * t,)) for t in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    expected = sorted(100 * t + k for t in range(4) for k in range(25))
    assert sorted(r["seed"] for r in store.load()) == expected


def test_append_fsyncs_the_results_file_after_writing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = ResultStore(tmp_path / "results.jsonl")
    store.append(record(0))
    synced: list[tuple[int, bytes]] = []
    real_fsync = os.fsync

    def spy(fd: int) -> None:
        # The descriptor is the results file's, and the new line is already in it.
        assert os.path.samestat(os.fstat(fd), os.stat(store.path))
        synced.append((fd, store.path.read_bytes()))
        real_fsync(fd)

    monkeypatch.setattr(store_module.os, "fsync", spy)
    store.append(record(1))
    assert len(synced) == 1
    assert synced[0][1].count(b"\n") == 2 and b'"seed": 1' in synced[0][1]


def test_append_fails_loudly_if_fsync_fails(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = ResultStore(tmp_path / "results.jsonl")

    def fail(fd: int) -> None:
        raise OSError("simulated fsync failure")

    monkeypatch.setattr(store_module.os, "fsync", fail)
    with pytest.raises(OSError, match="simulated fsync failure"):
        store.append(record(0))  # a record that may not be on disk is never reported as saved


# ----------------------------------------------------------------------------- resume keys


def test_episode_key_is_normalised() -> None:
    key = episode_key(record(3))
    assert key == ("tracking", "spin", 10, 3, 120, 0.0, 0.0, None, None, None, None)
    same = record(3.0, n_agents=10.0, noise_sigma=0, dropout_rate=0.0, coupling="", variant=None)
    assert episode_key(same) == key
    assert episode_key(record(3, coupling="product")) != key
    assert episode_key(record(3, variant="mapper=better")) != key
    assert episode_key(record(3, noise_sigma=0.5)) != key
    assert episode_key(record(3, starts="paper")) != key  # a replayed start is not the seeded one
    assert episode_key(record(3, arena_size=100)) == episode_key(record(3, arena_size=100.0)) != key
    assert episode_key(record(3, arena_size=316.2)) != episode_key(record(3, arena_size=100.0))  # another density


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ({"scenario": "tracking", "policy": "spin", "n_agents": 10, "seed": 0}, "lacks .*'steps'"),
        (record(n_agents=True), "'n_agents' must be an integer"),
        (record(seed=1.5), "'seed' must be an integer"),
        (record(scenario=""), "'scenario' must be a non-empty string"),
        (record(noise_sigma="high"), "'noise_sigma' must be a number"),
        (record(variant=3), "'variant' must be a string or null"),
    ],
)
def test_episode_key_errors(bad: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        episode_key(bad)


def test_done_keys_let_a_rerun_skip_finished_episodes(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "results.jsonl")
    assert store.done_keys() == set()
    store.append(record(0, final=1.0))
    store.append(record(1, final=2.0, noise_sigma=1.0))
    with open(store.path, "a") as f:
        f.write("garbage\n")
    planned = [record(s, noise_sigma=n) for s in (0, 1) for n in (0.0, 1.0)]
    with pytest.warns(UserWarning, match="corrupt lines"):
        done = store.done_keys()
    todo = [p for p in planned if episode_key(p) not in done]
    assert [(p["seed"], p["noise_sigma"]) for p in todo] == [(0, 1.0), (1, 0.0)]


# ----------------------------------------------------------------------------- atomic writes


def _no_temp_files(directory: Path) -> bool:
    return not [p for p in directory.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("failure", ["mid_write", "fsync", "replace"])
def test_atomic_write_keeps_old_file_if_writer_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, failure: str
) -> None:
    target = tmp_path / "table.md"
    atomic_write_text(target, "old table\n")

    def half_then_fail(fd: int, data: bytes) -> None:
        os.write(fd, data[: len(data) // 2])
        raise OSError("disk full")

    def fail(*args: object) -> None:
        raise OSError("simulated failure")

    if failure == "mid_write":
        monkeypatch.setattr(_io, "_write_all", half_then_fail)
    elif failure == "fsync":
        monkeypatch.setattr(_io.os, "fsync", fail)
    else:
        monkeypatch.setattr(_io.os, "replace", fail)
    with pytest.raises(OSError):
        write_table(target, [{"a": 1.0}] * 100)
    assert target.read_text() == "old table\n"
    assert _no_temp_files(tmp_path)


def test_atomic_write_replaces_and_keeps_mode(tmp_path: Path) -> None:
    target = tmp_path / "out" / "table.csv"
    atomic_write_text(target, "a\n")
    os.chmod(target, 0o640)
    atomic_write_text(target, "b\n")
    assert target.read_text() == "b\n"
    assert target.stat().st_mode & 0o777 == 0o640
    assert _no_temp_files(target.parent)
    with pytest.raises(TypeError, match="text must be str"):
        atomic_write_text(target, b"bytes")  # type: ignore[arg-type]


def test_write_table_formats(tmp_path: Path) -> None:
    rows = [{"policy": "SPIN", "final": 12.3456, "n": 5}, {"policy": "A|B", "final": None, "n": 3}]
    md = format_markdown_table(rows)
    assert md.splitlines() == [
        "| policy | final | n |",
        "|---|---:|---:|",
        "| SPIN | 12.346 | 5 |",
        "| A\\|B |  | 3 |",
    ]
    assert format_csv_table(rows, columns=["n", "final"]) == "n,final\n5,12.3456\n3,\n"
    assert write_table(tmp_path / "t.md", rows).read_text() == md
    assert (tmp_path / "t.csv").exists() is False
    write_table(tmp_path / "t.csv", rows)
    assert (tmp_path / "t.csv").read_text().startswith("policy,final,n\n")
    with pytest.raises(ValueError, match="path must end in '.md' or '.csv'"):
        write_table(tmp_path / "t.txt", rows)


# ----------------------------------------------------------------------------- summaries


def test_summarize_uses_population_std() -> None:
    records = [record(s, final=v, label="x", flag=True) for s, v in enumerate([1.0, 2.0, 3.0, 4.0])]
    records.append(record(0, policy="apf", final=7.0, extra=1.0))
    rows = summarize(records)
    assert [r["policy"] for r in rows] == ["spin", "apf"]
    spin = rows[0]
    assert spin["n_seeds"] == 4
    assert spin["final_mean"] == pytest.approx(2.5)
    assert spin["final_std"] == pytest.approx(math.sqrt(1.25))  # ddof=0, not sqrt(5/3)
    assert "seed_mean" not in spin and "flag_mean" not in spin and "label_mean" not in spin
    assert rows[1]["final_std"] == 0.0 and rows[1]["extra_mean"] == 1.0
    assert spin["noise_sigma"] == 0.0 and spin["coupling"] is None  # absent key fields
    coarse = summarize(records, group_by=("scenario",), metrics=["final", "missing"])
    assert coarse[0]["n_seeds"] == 5 and coarse[0]["final_mean"] == pytest.approx(3.4)
    assert coarse[0]["missing_mean"] is None


# ----------------------------------------------------------------------------- paper tables


def test_load_paper_tables() -> None:
    table1 = load_paper_table("table1")
    assert len(table1) == 12
    spin = next(r for r in table1 if r["scenario"] == "tracking" and r["method"] == "SPIN")
    assert spin["final"] == 12.079 and spin["voronoi_variance"] == 663049.351
    table2 = load_paper_table("table2")
    assert sorted({r["n_agents"] for r in table2}) == [25.0, 50.0, 75.0, 100.0]
    assert all(isinstance(v, float) for r in table2 for k, v in r.items() if k != "method")
    with pytest.raises(ValueError, match="name must be 'table1' or 'table2'"):
        load_paper_table("table3")  # type: ignore[arg-type]
