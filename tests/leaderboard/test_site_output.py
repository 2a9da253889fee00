"""Where ``spin-leaderboard site`` writes without ``--out``: results/site, said in its one line of output."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from leaderboard.cli import main


@pytest.fixture(autouse=True)
def _keep_sys_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "path", list(sys.path))  # main() may change sys.path


def _ablation_folder(parent: Path) -> Path:
    folder = parent / "ablation"
    folder.mkdir()
    (folder / "study.json").write_text(json.dumps({"study": "ablation"}))
    (folder / "table.csv").write_text("scenario,method,iqm\ntracking,SPIN,13.16\n")
    return folder


def test_the_default_site_goes_beside_the_results_and_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    folder = _ablation_folder(tmp_path)
    assert main(["site", "--from", str(folder)]) == 0
    assert (tmp_path / "results" / "site" / "index.html").is_file()
    assert not (tmp_path / "site").exists()  # mkdocs build's folder stays the documentation's
    assert capsys.readouterr().out == (
        "wrote results/site/index.html (the default; --out SITE chooses another folder) from 1 result folder; "
        "open it in a browser, no server needed\n"
    )


def test_an_explicit_out_is_named_as_given(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    folder = _ablation_folder(tmp_path)
    assert main(["site", "--from", str(folder), "--out", "web"]) == 0
    assert capsys.readouterr().out == (
        "wrote web/index.html from 1 result folder; open it in a browser, no server needed\n"
    )
