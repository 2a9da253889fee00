"""``spin-mappo-train`` refuses to destroy a run folder or to change a run it resumes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mappo_training.checkpoint import load_checkpoint
from mappo_training.cli import main
from mappo_training.config import TrainConfig
from mappo_training.run_folder import RunFolderError
from mappo_training.trainer import train

from .conftest import tiny_config

# The finished run is made once: one worker runs every test that reads it.
pytestmark = pytest.mark.xdist_group("cli_run")

TINY = [
    "--scenario",
    "tracking",
    "--no-progress",
    "--set",
    "n_envs=2",
    "--set",
    "minibatch_frames=120",
    "--set",
    "ppo_epochs=1",
    "--set",
    "eval_seeds=(100,)",
]


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished two-iteration run (480 frames) made by the CLI."""
    out = tmp_path_factory.mktemp("cli_run") / "run"
    assert main([*TINY, "--frames", "480", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ([], "is not empty"),
        (["--resume", "--n-agents", "12"], "cannot change n_agents=12 (the run has 10)"),
        (["--resume", "--seed", "3"], "cannot change seed=3 (the run has 0)"),
        (["--resume", "--set", "lr=0.01"], "cannot change lr=0.01"),
        (["--resume", "--frames", "240"], "has done 2 iterations (480 frames); total_frames=240 is below that"),
    ],
)
def test_a_refused_command_exits_2_and_touches_nothing(
    run: Path, extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _snapshot(run)
    assert main([*TINY, "--frames", "480", "--out", str(run), *extra]) == 2
    assert message in capsys.readouterr().err
    assert _snapshot(run) == before


def test_resume_as_another_scenario_is_refused(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = _snapshot(run)
    args = [a if a != "tracking" else "coverage" for a in TINY]
    assert main([*args, "--out", str(run), "--resume"]) == 2
    assert "is a tracking run; cannot resume it as coverage" in capsys.readouterr().err
    assert _snapshot(run) == before


def test_a_new_run_never_overwrites_a_folder_with_other_files(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(RunFolderError, match=r"not empty \(notes.txt\)"):
        train(tiny_config("tracking"), tmp_path, progress=False)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


@pytest.mark.slow
def test_resume_keeps_the_runs_own_settings_and_says_when_nothing_is_left(
    run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "copy"
    copy.mkdir()
    for p in run.iterdir():
        (copy / p.name).write_bytes(p.read_bytes())
    # No --frames, --seed or --n-agents: the run's own; it is complete, so nothing trains.
    assert main([*TINY, "--out", str(copy), "--resume"]) == 0
    captured = capsys.readouterr()
    assert "has already done its 480 frames: nothing to train" in captured.err
    assert json.loads(captured.out.strip().splitlines()[-1])["iteration"] == 2
    assert main([*TINY, "--out", str(copy), "--resume", "--frames", "720"]) == 0
    assert load_checkpoint(copy / "checkpoint.pt")["iteration"] == 3
    other_n = TrainConfig.from_dict({**load_checkpoint(copy / "checkpoint.pt")["config"], "n_agents": 8})
    with pytest.raises(RunFolderError, match=r"cannot change n_agents=8 \(the run has 10\)"):
        train(other_n, copy, resume=True, progress=False)
