"""Files an attacker plants: checkpoints that hang or never end, symlinks in a results folder, stale helpers.

Each guard is tried from the refusing side with its exact message, and its size bound exactly
on the line and one byte over.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.execution.parallel import run_sweep
from leaderboard.reports.site import build_site
from leaderboard.sandbox import factories
from leaderboard.sandbox.factories import PolicyError, policy_fingerprint, read_regular_file
from leaderboard.storage.store import ResultStore, current_records


def _mappo_spec(path: Path) -> EpisodeSpec:
    return EpisodeSpec("tracking", "mappo", seed=0, steps=3, policy_options=(("checkpoint", str(path)),))


@pytest.mark.parametrize(
    ("make", "kind"),
    [
        (lambda p: os.mkfifo(p), "a FIFO"),
        (lambda p: os.symlink("/dev/zero", p), "a character device"),
        (lambda p: os.mkdir(p), "a folder"),
    ],
    ids=["fifo", "dev-zero-symlink", "folder"],
)
def test_a_checkpoint_that_is_no_regular_file_fails_its_cells_naming_it_without_reading(
    tmp_path: Path, make: object, kind: str
) -> None:
    path = tmp_path / "tracking.pt"
    make(path)  # type: ignore[operator]
    expected = f"mappo checkpoint {path} is invalid: it is {kind}; expected a regular file"
    with pytest.raises(PolicyError) as err:
        policy_fingerprint("mappo", "tracking", {"checkpoint": str(path)})
    assert str(err.value) == expected
    specs = [EpisodeSpec("tracking", "apf", seed=0, steps=3), _mappo_spec(path)]
    result = run_sweep(specs, ResultStore(tmp_path / "r.jsonl"), workers=1, progress=False, report=lambda _: None)
    assert [r["policy"] for r in result.records] == ["apf"]
    assert [f.message for f in result.failures] == [expected]


def test_a_checkpoint_over_the_size_bound_is_refused_and_one_on_it_is_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(factories, "MAX_CHECKPOINT_BYTES", 1000)
    on, over = tmp_path / "on.pt", tmp_path / "over.pt"
    on.write_bytes(b"x" * 1000)
    over.write_bytes(b"x" * 1001)
    assert "checkpoint sha256:" in policy_fingerprint("mappo", "tracking", {"checkpoint": str(on)})
    with pytest.raises(PolicyError) as err:
        policy_fingerprint("mappo", "tracking", {"checkpoint": str(over)})
    assert str(err.value) == f"mappo checkpoint {over} is invalid: it has more than 1,000 bytes; expected at most 1,000"


def test_read_regular_file_stops_at_its_bound_even_where_the_size_says_nothing(tmp_path: Path) -> None:
    path = tmp_path / "f.bin"
    path.write_bytes(b"abc")
    assert read_regular_file(path, 3) == b"abc"
    with pytest.raises(ValueError, match=r"^file .* is invalid: it has more than 2 bytes; expected at most 2$"):
        read_regular_file(path, 2)
    with pytest.raises(ValueError, match=r"^file /proc/self/status is invalid: it has more than 10 bytes"):
        read_regular_file("/proc/self/status", 10)  # st_size 0: only the read finds out


# ----------------------------------------------------------------------------- the site


def _records(tmp_path: Path) -> list[dict[str, object]]:
    store = ResultStore(tmp_path / "fresh.jsonl")
    specs = [EpisodeSpec("tracking", "apf", seed=s, steps=3) for s in (0, 1, 2, 3)]
    return run_sweep(specs, store, workers=1, progress=False, report=lambda _: None).records


def test_the_site_copies_no_symlink_and_shows_only_the_current_records(tmp_path: Path) -> None:
    records = _records(tmp_path)
    folder = tmp_path / "results"
    folder.mkdir()
    old = [{**r, "fingerprint": "source sha256:old", "final": 999.0} for r in records]
    current = [records[0], records[1], records[1]]  # an edited policy's rerun of two seeds, one line twice
    lines = [json.dumps(r) for r in [*old, *current]]
    (folder / "results.jsonl").write_text("\n".join(lines) + "\n")
    (folder / "study.json").write_text('{"study": "run", "argv": ["spin-leaderboard", "run"]}\n')
    os.symlink("/etc/passwd", folder / "passwd.csv")
    (tmp_path / "elsewhere.md").write_text("not this folder's\n")
    os.symlink(tmp_path / "elsewhere.md", folder / "notes.md")
    selected = current_records([*old, *current])
    assert [(r["seed"], r["fingerprint"]) for r in selected] == [
        (0, records[0]["fingerprint"]),
        (1, records[1]["fingerprint"]),
    ]
    index = build_site([folder], tmp_path / "site").read_text()
    copied = sorted(p.name for p in (tmp_path / "site" / "data" / "results").iterdir())
    assert copied == ["results.jsonl", "study.json"]
    assert "2 episodes" in index and "999" not in index


def test_current_records_keep_the_last_line_of_each_episode() -> None:
    base = {"scenario": "tracking", "policy": "p:make", "n_agents": 10, "seed": 0, "steps": 3, "fingerprint": "a"}
    lines = [{**base, "final": 1.0}, {**base, "seed": 1, "final": 2.0}, {**base, "final": 3.0}]
    assert [(r["seed"], r["final"]) for r in current_records(lines)] == [(0, 3.0), (1, 2.0)]


def test_current_records_come_in_the_tables_order_whatever_order_the_lines_are_in() -> None:
    def line(policy: str, seed: int, **extra: object) -> dict[str, object]:
        return {
            "scenario": "tracking",
            "policy": policy,
            "n_agents": 10,
            "seed": seed,
            "steps": 3,
            "fingerprint": "a",
            **extra,
        }

    # Built-ins in the registry's order (spin, apf, cbba, …), then third-party policies by name;
    # within a method by variant, coupling, N, noise, dropout and seed.
    want = [
        line("spin", 0),
        line("spin", 0, coupling="interference"),
        line("apf", 0, n_agents=10),
        line("apf", 0, n_agents=10, noise_sigma=1.0),
        line("apf", 1, n_agents=10, noise_sigma=1.0),
        line("apf", 0, n_agents=25),
        line("cbba", 0),
        line("a_team:make", 0),
        line("z_team:make", 0),
    ]
    for shift in range(len(want)):
        got = current_records(want[shift:][::-1] + want[:shift])
        assert [(r["policy"], r.get("coupling"), r["n_agents"], r.get("noise_sigma"), r["seed"]) for r in got] == [
            (r["policy"], r.get("coupling"), r["n_agents"], r.get("noise_sigma"), r["seed"]) for r in want
        ]


# ----------------------------------------------------------------------------- the resume fingerprint

POLICY = """
import numpy as np
SPIN_BENCH_DATA_FILES = ("gain.txt",)

class Lazy:
    def __init__(self, agents):
        self.agents = agents
    def reset(self, seed=None):
        pass
    def act(self, observations):
        import lazy_helper  # imported only once it plays, not at import
        return {a: np.array([lazy_helper.GAIN, 0, 0, 0, 0], np.float32) for a in self.agents}

def make(env):
    return Lazy(env.possible_agents)
"""


@pytest.mark.slow
def test_an_edited_helper_imported_in_act_or_a_declared_data_file_is_never_served_stale(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "lazy_policy.py").write_text(POLICY)
    (tmp_path / "lazy_helper.py").write_text("GAIN = 0.5\n")
    (tmp_path / "gain.txt").write_text("1\n")
    store = ResultStore(tmp_path / "r.jsonl")
    specs = [EpisodeSpec("tracking", "lazy_policy:make", seed=0, steps=3)]

    def run() -> tuple[int, str]:
        result = run_sweep(specs, store, workers=1, progress=False, report=lambda _: None)
        assert not result.failures
        return result.reused, str(result.records[0]["fingerprint"])

    first = run()
    (tmp_path / "lazy_helper.py").write_text("GAIN = 0.9\n")
    second = run()
    (tmp_path / "gain.txt").write_text("2\n")
    third = run()
    assert (first[0], second[0], third[0]) == (0, 0, 0)
    assert len({first[1], second[1], third[1]}) == 3


def test_a_malformed_data_file_declaration_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "declares_badly.py").write_text("SPIN_BENCH_DATA_FILES = 'weights.npz'\n")
    import declares_badly  # noqa: F401

    with pytest.raises(PolicyError) as err:
        factories.module_fingerprint("declares_badly")
    assert str(err.value) == (
        "declares_badly.SPIN_BENCH_DATA_FILES='weights.npz' is invalid: expected a tuple of path strings"
    )
