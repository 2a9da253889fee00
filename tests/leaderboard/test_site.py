"""``spin-leaderboard site`` in a real browser: Debian's chromium driven by Playwright, from file://.

The site is built from three small real result folders (Table 1 at the paper's horizon, so
the paper's rows appear; a latency study; a verification), then loaded headless: no console
error, no request leaves the disk, every method is in its scenario's table, headers sort,
every image loads. On a laptop's 1,400 px and a phone's 400 px the columns a visitor comes
for are on screen without scrolling, and each table's "more columns" button shows the rest.
"""

from __future__ import annotations

import csv
import json
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import Browser, Page, sync_playwright

from leaderboard.cli import main
from leaderboard.reports.site import STUDY_TITLES, build_site, detect_study
from leaderboard.reports.site_tables import SAFETY_SUMMARY, key_columns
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
#: The widths the page is read at: a laptop's and a phone's.
VIEWPORTS: Mapping[str, dict[str, int]] = {
    "laptop": {"width": 1400, "height": 900},
    "phone": {"width": 400, "height": 800},
}
#: Per section, the headers of the columns a visitor comes for: on screen at every width.
KEY_HEADERS: Mapping[str, tuple[str, ...]] = {
    "run": ("Method", "Final", "IQM [95% CI]", SAFETY_SUMMARY),
    "latency": ("Method", "p50 ms", "p99 ms"),
    "verify": ("Method", "Public IQM", "Fresh IQM [95% CI]", "Flag"),
}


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
def browser() -> Iterator[Browser]:
    with sync_playwright() as pw:
        launched = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield launched
        launched.close()


def _open(browser: Browser, site: Path, viewport: dict[str, int]) -> tuple[Page, list[str], list[str]]:
    """A new tab on the site, with the console errors and the requests it records."""
    errors: list[str] = []
    requests: list[str] = []
    tab = browser.new_page(viewport=viewport)
    tab.on("console", lambda m: errors.append(m.text) if m.type in ("error", "warning") else None)
    tab.on("pageerror", lambda e: errors.append(str(e)))
    tab.on("requestfailed", lambda r: errors.append(f"failed: {r.url}"))
    tab.on("request", lambda r: requests.append(r.url))
    tab.goto((site / "index.html").as_uri())
    tab.wait_for_load_state("load")
    return tab, errors, requests


@pytest.fixture(scope="module")
def page(browser: Browser, site: Path) -> Iterator[tuple[Page, list[str], list[str]]]:
    opened = _open(browser, site, dict(VIEWPORTS["laptop"]))
    yield opened
    opened[0].close()


@pytest.fixture(params=list(VIEWPORTS))
def screen(request: pytest.FixtureRequest, browser: Browser, site: Path) -> Iterator[tuple[Page, int, list[str]]]:
    """The site freshly loaded at each width (a toggle clicked in one test stays out of the next)."""
    viewport = dict(VIEWPORTS[request.param])
    tab, errors, _ = _open(browser, site, viewport)
    yield tab, viewport["width"], errors
    tab.close()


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
    # The page names its scenario in the table's heading, and adds the mean of each episode's smallest
    # separation and a one-cell safety summary.
    assert [h for h in shown if h not in ("Min. sep. (mean)", SAFETY_SUMMARY)] == [h for h in cli if h != "Scenario"]


def _sorts_both_ways(tab: Page, table: str, header: str) -> None:
    """Click ``header`` twice: ascending, then descending, empty cells last both times."""
    index = _header_index(tab, table, header)
    numeric = tab.locator(f"{table} thead th").nth(index).get_attribute("data-sort") == "number"

    def keys() -> list[Any]:
        values = _column(tab, table, index)
        filled = [v for v in values if v != ""]
        assert values == filled + [""] * (len(values) - len(filled)), values  # empty cells go last
        return [float(v) for v in filled] if numeric else [v.lower() for v in filled]

    th = tab.locator(f"{table} thead th").nth(index)
    th.click()
    assert th.get_attribute("aria-sort") == "ascending"
    assert keys() == sorted(keys())
    th.click()
    assert th.get_attribute("aria-sort") == "descending"
    assert keys() == sorted(keys(), reverse=True)


@pytest.mark.parametrize("header", ["Final", "Method", "IQM [95% CI]", SAFETY_SUMMARY])
def test_clicking_a_header_sorts_its_table(page: tuple[Page, list[str], list[str]], header: str) -> None:
    tab, _, _ = page
    _sorts_both_ways(tab, '#run table[data-scenario="coverage"]', header)


def _headers(tab: Page, table: str) -> list[dict[str, Any]]:
    """Each header cell of ``table``: its text, whether it is displayed, and its box's left and right edges."""
    return tab.eval_on_selector_all(
        f"{table} thead th",
        """hs => hs.map(h => {
            const box = h.getBoundingClientRect();
            return {text: h.textContent.trim(), shown: box.width > 0, left: box.left, right: box.right};
        })""",
    )


def test_the_key_columns_are_on_screen_without_scrolling(screen: tuple[Page, int, list[str]]) -> None:
    tab, width, errors = screen
    assert errors == []
    assert tab.evaluate("document.documentElement.scrollWidth") <= width  # the page itself never scrolls sideways
    tables = _tables(tab)
    assert {section for section, _ in tables} == set(KEY_HEADERS)
    for section, scenario in tables:
        table = f'#{section} table[data-scenario="{scenario}"]'
        headers = {h["text"]: h for h in _headers(tab, table)}
        for text in KEY_HEADERS[section]:
            cell = headers[text]
            assert cell["shown"] and 0 <= cell["left"] and cell["right"] <= width, (table, width, cell)
        # Collapsed, a table needs no scrolling of its own either.
        overflow = tab.eval_on_selector(table, "t => t.parentElement.scrollWidth - t.parentElement.clientWidth")
        assert overflow <= 0, (table, width, overflow)
    font = tab.eval_on_selector("#run td", "td => parseFloat(getComputedStyle(td).fontSize)")
    assert font >= 13  # readable on a phone without zooming


def _tables(tab: Page) -> list[tuple[str, str]]:
    """``(section, scenario)`` of every table on the page."""
    return [
        (section, scenario)
        for section in KEY_HEADERS
        for scenario in tab.eval_on_selector_all(f"#{section} table", "ts => ts.map(t => t.dataset.scenario)")
    ]


def test_more_columns_shows_the_rest_of_each_table(screen: tuple[Page, int, list[str]]) -> None:
    tab, width, _ = screen
    tables = _tables(tab)
    assert len(tables) == 4  # Table 1's Tracking and Dispersion, latency's and verify's Tracking
    for section, scenario in tables:
        selector = f'#{section} table[data-scenario="{scenario}"]'
        before = _headers(tab, selector)
        hidden = [h["text"] for h in before if not h["shown"]]
        assert hidden, selector
        button = tab.locator(f'#{section} div.table:has(table[data-scenario="{scenario}"]) button.more')
        assert button.get_attribute("aria-expanded") == "false"
        assert button.inner_text().startswith(f"more columns ({len(hidden)})")
        button.click()
        after = _headers(tab, selector)
        assert [h["text"] for h in after] == [h["text"] for h in before]
        assert all(h["shown"] for h in after), (selector, width)
        assert button.get_attribute("aria-expanded") == "true"
        assert tab.evaluate("document.documentElement.scrollWidth") <= width  # a wide table scrolls in its own box
        button.click()
        assert [h["text"] for h in _headers(tab, selector) if not h["shown"]] == hidden


def test_a_table_sorts_on_a_phone_and_by_a_column_behind_the_toggle(browser: Browser, site: Path) -> None:
    tab, errors, _ = _open(browser, site, dict(VIEWPORTS["phone"]))
    table = '#run table[data-scenario="tracking"]'
    _sorts_both_ways(tab, table, "Final")
    tab.locator("#run div.table").first.locator("button.more").click()
    _sorts_both_ways(tab, table, "Path Len.")
    assert errors == []
    tab.close()


def test_without_the_script_every_column_is_shown_and_no_button(browser: Browser, site: Path) -> None:
    context = browser.new_context(java_script_enabled=False, viewport=dict(VIEWPORTS["laptop"]))
    tab = context.new_page()
    tab.goto((site / "index.html").as_uri())
    headers = _headers(tab, '#run table[data-scenario="tracking"]')
    assert len(headers) > len(KEY_HEADERS["run"]) and all(h["shown"] for h in headers)
    assert not tab.locator("button.more").first.is_visible()
    context.close()


@pytest.mark.parametrize(
    ("shown", "values", "key"),
    [
        # Robustness: σ tells the rows apart, r is the same in every row.
        (
            ["σ", "r", "Seeds", "final_mean", "iqm", "degradation_pct"],
            {"σ": [0.0, 0.1], "r": [0.0, 0.0]},
            ["σ", "final_mean", "iqm"],
        ),
        # The tensor bench: its timings and the clique size.
        (
            ["Clique size", "χ", "Draws", "mps_s_mean", "dense_s_mean", "speedup", "max_abs_diff"],
            {"Clique size": [2, 3]},
            ["Clique size", "mps_s_mean", "dense_s_mean", "speedup"],
        ),
        # Verification: both IQMs and the flag.
        (
            ["n_agents", "public_iqm", "fresh_iqm", "expected_low", "flagged", "side"],
            {"n_agents": [10, 10]},
            ["public_iqm", "fresh_iqm", "flagged"],
        ),
        # A table the page does not know is shown whole.
        (["speed", "colour"], {}, ["speed", "colour"]),
    ],
    ids=["robustness", "tensor-bench", "verify", "unknown"],
)
def test_the_key_columns_of_each_study(shown: list[str], values: dict[str, list[Any]], key: list[str]) -> None:
    rows = [{c: values.get(c, [1.0, 2.0])[i] for c in shown} for i in range(2)]
    assert key_columns(rows, shown) == key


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
