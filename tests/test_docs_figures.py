"""The durations and counts the docs quote come from docs/figures.json, through benchmarks/docs_figures.py."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("docs_figures", ROOT / "benchmarks" / "docs_figures.py")
assert _spec is not None and _spec.loader is not None
figures_tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(figures_tool)


def _copy(tmp_path: Path) -> tuple[Path, dict]:
    """The quoted files and the figures, copied to ``tmp_path``."""
    figures = figures_tool.load()
    for place in figures["quoted"]:
        target = tmp_path / place["file"]
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / place["file"], target)
    return tmp_path, figures


def test_every_quoted_place_shows_the_recorded_figure() -> None:
    assert figures_tool.stale_places(figures_tool.load()) == []


def test_every_figure_says_what_it_is_and_how_it_was_measured() -> None:
    for name, entry in figures_tool.load()["figures"].items():
        assert set(entry) == {"value", "what", "command", "measured"}, name
        assert isinstance(entry["value"], (int, float)) and entry["value"] > 0, name
        assert entry["what"] and entry["command"], name


def test_a_stale_figure_is_named_with_what_it_should_read_and_writing_mends_it(tmp_path: Path) -> None:
    root, figures = _copy(tmp_path)
    readme = root / "README.md"
    good = figures_tool.render(figures["quoted"][0]["template"], figures)
    stale = good.replace(f"{figures['figures']['default_run_warm_s']['value']:.0f} s after", "99 s after")
    assert stale != good
    readme.write_text(readme.read_text().replace(good, stale))
    assert figures_tool.stale_places(figures, root) == [f"README.md: {stale!r} should read {good!r}"]
    assert figures_tool.write_places(figures, root) == ["README.md"]
    assert figures_tool.stale_places(figures, root) == []
    assert readme.read_text() == (ROOT / "README.md").read_text()
    assert figures_tool.write_places(figures, root) == []  # nothing left to write


def test_a_changed_or_repeated_sentence_and_an_unquoted_figure_are_refused(tmp_path: Path) -> None:
    root, figures = _copy(tmp_path)
    place = figures["quoted"][0]
    good = figures_tool.render(place["template"], figures)
    readme = root / "README.md"
    text = readme.read_text()
    readme.write_text(text.replace(good, good.replace("the first time", "at first")))
    (message,) = figures_tool.stale_places(figures, root)
    assert message.startswith(f"README.md: the text {place['template']!r} occurs 0 times, expected once")
    with pytest.raises(ValueError, match="occurs 0 times, expected once; edit the template"):
        figures_tool.write_places(figures, root)
    readme.write_text(text + good)
    assert "occurs 2 times" in figures_tool.stale_places(figures, root)[0]
    readme.write_text(text)
    figures["figures"]["unquoted_s"] = {"value": 1, "what": "x", "command": "x", "measured": "x"}
    assert figures_tool.stale_places(figures, root) == ["docs/figures.json: the figure 'unquoted_s' is quoted nowhere"]


@pytest.mark.parametrize(
    ("seconds", "text"),
    [(0.4, "0 s"), (59.4, "59 s"), (59.5, "1 min 0 s"), (60, "1 min 0 s"), (61, "1 min 1 s"), (130.2, "2 min 10 s")],
)
def test_minutes_are_printed_as_the_docs_write_them(seconds: float, text: str) -> None:
    figures = {"figures": {"t": {"value": seconds}}}
    assert figures_tool.render("about {t:min} with", figures) == f"about {text} with"
    assert figures_tool.pattern("about {t:min} with").fullmatch(f"about {text} with")


def test_every_template_finds_what_it_renders_and_only_a_number_in_a_placeholder() -> None:
    figures = figures_tool.load()
    for place in figures["quoted"]:
        rendered = figures_tool.render(place["template"], figures)
        assert figures_tool.pattern(place["template"]).fullmatch(rendered), place
    assert figures_tool.pattern("in {x:.1f} s").fullmatch("in 1,234.5 s")
    assert not figures_tool.pattern("in {x:.1f} s").fullmatch("in many s")
    with pytest.raises(KeyError, match="nope"):
        figures_tool.render("{nope}", figures)


@pytest.mark.parametrize(
    ("line", "count"),
    [
        ("1889 tests collected in 9.12s", 1889),
        ("1508/1889 tests collected (381 deselected) in 8s", 1508),
        ("1 test collected in 0.1s", 1),
    ],
)
def test_the_collected_count_is_read_from_pytests_last_line(line: str, count: int) -> None:
    assert figures_tool.collected_count(line) == count


def test_a_collection_line_without_a_count_is_refused() -> None:
    with pytest.raises(ValueError, match=r"pytest's collection ended with 'no tests ran in 0.01s', not a count"):
        figures_tool.collected_count("no tests ran in 0.01s")


def test_the_figures_file_is_what_the_tool_would_save() -> None:
    text = (ROOT / "docs" / "figures.json").read_text()
    assert text == json.dumps(json.loads(text), indent=2, ensure_ascii=False) + "\n"
