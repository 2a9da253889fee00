"""``spin-leaderboard site`` in a real browser: Debian's chromium driven by Playwright, from file://.

The site is built from three small real result folders (Table 1 at the paper's horizon, so
the paper's rows appear; a latency study; a verification), then loaded headless: no console
error, no request leaves the disk, every method is in its scenario's table, headers sort,
every image loads.
"""

from __future__ import annotations

import csv
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import Page, sync_playwright

from leaderboard.cli import main
from leaderboard.reports.site import STUDY_TITLES, build_site, detect_study
from leaderboard.reports.tables import label
from leaderboard.storage.store import ResultStore

# The browser and the results folders are built once per module (one worker runs them all), and
# building them is what the fast tier leaves out.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("site")]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("results")
    saved = list(sys.path)
    quiet = ["--no-progress"]
    try:
        run = ["run", "--policies", "apf", "cbba", "--scenarios", "tracking", "coverage", "--seeds", "2"]
        assert main([*run, "--workers", "2", "--out", str(root / "run"), *quiet]) == 0
        lat = ["latency", "--policies", "apf", "cbba", "--scenarios", "tracking", "--trials", "1", "--steps", "4"]
        assert main([*lat, "--warmup", "1", "--out", str(root / "latency"), *quiet]) == 0
        ver = ["verify", "--policy", "apf", "--scenarios", "tracking", "--steps", "8", "--public-seeds", "2"]
        assert main([*ver, "--seeds", "3", "--out", str(root / "verify"), *quiet]) == 0
    finally:
        sys.path[:] = saved
    return {name: root / name for name in ("run", "latency", "verify")}


@pytest.fixture(scope="module")
def site(folders: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site")
    assert main(["site", "--from", *map(str, folders.values()), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def page(site: Path) -> Iterator[tuple[Page, list[str], list[str]]]:
    errors: list[str] = []
    requests: list[str] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        tab = browser.new_page(viewport={"width": 1280, "height": 900})
        tab.on("console", lambda m: errors.append(m.text) if m.type in ("error", "warning") else None)
        tab.on("pageerror", lambda e: errors.append(str(e)))
        tab.on("requestfailed", lambda r: errors.append(f"failed: {r.url}"))
        tab.on("request", lambda r: requests.append(r.url))
        tab.goto((site / "index.html").as_uri())
        tab.wait_for_load_state("load")
        yield tab, errors, requests
        browser.close()


def _column(tab: Page, table: str, index: int) -> list[str]:
    return tab.eval_on_selector_all(f"{table} tbody tr", f"rows => rows.map(r => r.cells[{index}].dataset.value)")


def _header_index(tab: Page, table: str, text: str) -> int:
    headers = tab.eval_on_selector_all(f"{table} thead th", "hs => hs.map(h => h.textContent.trim())")
    return headers.index(text)


def test_the_page_loads_from_disk_without_errors_or_network(page: tuple[Page, list[str], list[str]]) -> None:
    tab, errors, requests = page
    assert errors == []
    assert requests and all(url.startswith("file://") for url in requests), requests
    assert tab.title() == "spin-bench leaderboard"
    assert tab.eval_on_selector_all("section", "s => s.map(x => x.id)") == ["run", "latency", "verify"]


def test_every_method_is_in_its_scenarios_table_beside_the_papers_row(
    page: tuple[Page, list[str], list[str]], folders: dict[str, Path]
) -> None:
    tab, _, _ = page
    records = ResultStore(folders["run"] / "results.jsonl").load()
    for scenario in ("tracking", "coverage"):
        table = f'#run table[data-scenario="{scenario}"]'
        methods = tab.eval_on_selector_all(f"{table} tbody tr", "rows => rows.map(r => r.dataset.method)")
        assert set(methods) == {label(r) for r in records if r["scenario"] == scenario}
        assert tab.eval_on_selector_all(f"{table} tbody tr.paper", "rows => rows.length") == 2  # APF and CBBA
    latency_methods = tab.eval_on_selector_all('#latency table[data-scenario="tracking"] tbody tr', "r => r.length")
    assert latency_methods == 2
    assert tab.locator('#verify table[data-scenario="tracking"] tbody tr').count() == 1


def test_numeric_cells_carry_the_raw_numbers_of_the_tables(
    page: tuple[Page, list[str], list[str]], folders: dict[str, Path]
) -> None:
    tab, _, _ = page
    table = '#run table[data-scenario="tracking"]'
    iqm = _column(tab, table, _header_index(tab, table, "IQM [95% CI]"))
    with (folders["run"] / "table.csv").open(newline="") as handle:
        expected = [r["iqm"] for r in csv.DictReader(handle) if r["scenario"] == "tracking"]
    assert [float(v) if v else None for v in iqm] == [float(v) if v else None for v in expected]
    text = tab.inner_text(f"{table} tbody tr:first-child")
    assert " ± " in text and "[" in text  # mean ± std, IQM [low, high]


def test_the_run_tables_headers_are_the_command_lines(
    page: tuple[Page, list[str], list[str]], folders: dict[str, Path]
) -> None:
    tab, _, _ = page
    shown = tab.eval_on_selector_all(
        '#run table[data-scenario="tracking"] thead th', "hs => hs.map(h => h.textContent.trim())"
    )
    cli = [h.strip() for h in (folders["run"] / "table.md").read_text().splitlines()[0].strip("|").split("|")]
    # The page names its scenario in the table's heading, and adds the mean of each episode's smallest separation.
    assert [h for h in shown if h != "Min. sep. (mean)"] == [h for h in cli if h != "Scenario"]


@pytest.mark.parametrize("header", ["Final", "Method"])
def test_clicking_a_header_sorts_its_table(page: tuple[Page, list[str], list[str]], header: str) -> None:
    tab, _, _ = page
    table = '#run table[data-scenario="coverage"]'
    index = _header_index(tab, table, header)
    numeric = header != "Method"

    def keys() -> list[Any]:
        values = _column(tab, table, index)
        return [float(v) for v in values] if numeric else [v.lower() for v in values]

    th = tab.locator(f"{table} thead th").nth(index)
    th.click()
    assert th.get_attribute("aria-sort") == "ascending"
    assert keys() == sorted(keys())
    th.click()
    assert th.get_attribute("aria-sort") == "descending"
    assert keys() == sorted(keys(), reverse=True)


def test_every_figure_loads_and_the_raw_results_are_linked(page: tuple[Page, list[str], list[str]], site: Path) -> None:
    tab, _, _ = page
    images = tab.eval_on_selector_all(
        "img", "imgs => imgs.map(i => [i.getAttribute('src'), i.complete, i.naturalWidth])"
    )
    names = {Path(src).name for src, _, _ in images}
    expected = {"table1.png", "probability_of_improvement.png", "performance_profiles.png", "latency.png"}
    assert expected <= names
    assert all(done and width > 0 for _, done, width in images), images
    links = tab.eval_on_selector_all("a[href$='results.jsonl']", "a => a.map(x => x.getAttribute('href'))")
    assert {"data/run/results.jsonl", "data/latency/results.jsonl"} <= set(links)
    assert all((site / href).is_file() for href in links)


def test_folders_without_a_manifest_are_recognised_and_bad_folders_refused(
    folders: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bare = tmp_path / "old"
    bare.mkdir()
    for name in ("results.jsonl", "table1.png"):
        (bare / name).write_bytes((folders["run"] / name).read_bytes())
    assert detect_study(bare) == "run"
    assert "data-scenario" in build_site([bare], tmp_path / "site").read_text()
    assert main(["site", "--from", str(tmp_path / "missing"), "--out", str(tmp_path / "s")]) == 2
    assert "--from" in capsys.readouterr().err


@pytest.mark.parametrize("study", ["ablation", "budget"])
def test_ablation_and_budget_folders_get_their_own_section(study: str, tmp_path: Path) -> None:
    folder = tmp_path / study
    folder.mkdir()
    (folder / "study.json").write_text(json.dumps({"study": study}))
    (folder / "table.csv").write_text("scenario,method,iqm\ntracking,SPIN,13.16\n")
    assert detect_study(folder) == study
    page = build_site([folder], tmp_path / "site").read_text()
    assert STUDY_TITLES[study] in page and "13.16" in page
