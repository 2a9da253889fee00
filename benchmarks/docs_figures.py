"""The durations and test counts the docs quote, from one file: ``docs/figures.json``.

Each figure is measured once, by a command this script runs, and recorded there with the
command, the date and the machine; every place in the docs that quotes it is listed there as
a template (``"about {default_run_cold_s:.0f} s"``), so that the figure is written into each
place by this script and no place can drift from the others. ``tests/test_docs_figures.py``
checks that every place shows the recorded value; ``--check`` (run by CI) also checks the test
counts against pytest's collection.

Usage::

    python benchmarks/docs_figures.py                      # write every quoted place from docs/figures.json
    python benchmarks/docs_figures.py --check              # exit 1 naming each place or count that disagrees
    python benchmarks/docs_figures.py --measure counts     # collect the tests again (seconds), record, write
    python benchmarks/docs_figures.py --measure default_run suite   # re-time them (about 4 minutes), record, write

Measure durations on a quiet machine: the docs quote them as this machine's (2 cores).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import string
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures.json"
#: A figure's number as the docs print it: ``12``, ``1,890``, ``15.9``; ``:min`` as ``2 min 3 s``.
_NUMBER = r"[0-9][0-9,]*(?:\.[0-9]+)?"
_MINUTES = r"(?:[0-9]+ min )?[0-9]+ s"


class _Formatter(string.Formatter):
    """``str.format`` plus the ``min`` spec: a duration in seconds as ``2 min 3 s`` (``45 s`` under a minute)."""

    def format_field(self, value: Any, format_spec: str) -> str:
        if format_spec == "min":
            minutes, seconds = divmod(round(value), 60)
            return f"{minutes} min {seconds} s" if minutes else f"{seconds} s"
        return super().format_field(value, format_spec)


def load(path: Path = FIGURES) -> dict[str, Any]:
    """The figures file: ``{"figures": {name: {"value", "what", "command", "measured"}}, "quoted": [...]}``."""
    return json.loads(path.read_text(encoding="utf-8"))


def values(figures: dict[str, Any]) -> dict[str, float | int]:
    """Every figure's recorded value, by name."""
    return {name: entry["value"] for name, entry in figures["figures"].items()}


def render(template: str, figures: dict[str, Any]) -> str:
    """``template`` with the recorded values in its placeholders.

    Raises:
        KeyError: a placeholder names no recorded figure.
    """
    return _Formatter().format(template, **values(figures))


def pattern(template: str) -> re.Pattern[str]:
    """A regex matching ``template`` with any figure in each placeholder (to find a stale place)."""
    parts = []
    for literal, name, spec, _ in _Formatter().parse(template):
        parts.append(re.escape(literal))
        if name is not None:
            parts.append(_MINUTES if spec == "min" else _NUMBER)
    return re.compile("".join(parts))


def stale_places(figures: dict[str, Any], root: Path = ROOT) -> list[str]:
    """What disagrees with the recorded values: one line per quoted place that is stale or missing."""
    problems = []
    for place in figures["quoted"]:
        text = (root / place["file"]).read_text(encoding="utf-8")
        found = pattern(place["template"]).findall(text)
        want = render(place["template"], figures)
        if len(found) != 1:
            problems.append(
                f"{place['file']}: the text {place['template']!r} occurs {len(found)} times, expected once "
                "(edit the template in docs/figures.json when the sentence changes)"
            )
        elif found[0] != want:
            problems.append(f"{place['file']}: {found[0]!r} should read {want!r}")
    for name in values(figures):
        if not any(name in _names(place["template"]) for place in figures["quoted"]):
            problems.append(f"docs/figures.json: the figure {name!r} is quoted nowhere")
    return problems


def _names(template: str) -> set[str]:
    return {name for _, name, _, _ in _Formatter().parse(template) if name is not None}


def write_places(figures: dict[str, Any], root: Path = ROOT) -> list[str]:
    """Write the recorded values into every quoted place; returns the files changed.

    Raises:
        ValueError: a place's text is not found exactly once (the sentence around it changed).
    """
    changed: dict[str, str] = {}
    for place in figures["quoted"]:
        path = place["file"]
        text = changed.get(path, (root / path).read_text(encoding="utf-8"))
        matches = list(pattern(place["template"]).finditer(text))
        if len(matches) != 1:
            raise ValueError(
                f"{path}: the text {place['template']!r} occurs {len(matches)} times, expected once; "
                "edit the template in docs/figures.json to the sentence as it now reads"
            )
        match = matches[0]
        changed[path] = text[: match.start()] + render(place["template"], figures) + text[match.end() :]
    written = []
    for path, text in changed.items():
        target = root / path
        if target.read_text(encoding="utf-8") != text:
            tmp = target.with_name(f".{target.name}.tmp")
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(target)
            written.append(path)
    return written


# ------------------------------------------------------------------ measurements
def _collected(*marker: str) -> int:
    """How many tests pytest collects (``marker``: e.g. ``("-m", "not slow")``)."""
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "tests", "--collect-only", "-p", "no:cacheprovider", *marker],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    counts = [line for line in out.splitlines() if " collected" in line]
    return collected_count(counts[-1] if counts else out.strip().splitlines()[-1])


def collected_count(last_line: str) -> int:
    """The selected tests of pytest's ``--collect-only`` count line (``1508/1890 tests collected (…)``).

    Raises:
        ValueError: the line gives no count.
    """
    found = re.match(r"(\d+)(?:/\d+)? tests? collected", last_line)
    if found is None:
        raise ValueError(f"pytest's collection ended with {last_line!r}, not a count of collected tests")
    return int(found.group(1))


def measure_counts() -> dict[str, float | int]:
    """The whole suite's and the fast tier's test counts, from pytest's collection."""
    return {"suite_tests": _collected(), "fast_tests": _collected("-m", "not slow")}


def _pytest_seconds(*marker: str) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "pytest", "tests", "-n", "auto", "-p", "no:cacheprovider", *marker]
    result = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    summary = result.stdout.strip().splitlines()[-1]
    found = re.search(r"passed.* in ([0-9.]+)s", summary)
    if result.returncode != 0 or found is None:
        raise RuntimeError(f"{' '.join(cmd)} failed: {summary}")
    return float(found.group(1))


def measure_suite() -> dict[str, float | int]:
    """The README's test command and the fast tier, timed by pytest (kernels compiled by an earlier run)."""
    return {"suite_s": _pytest_seconds(), "fast_s": _pytest_seconds("-m", "not slow"), **measure_counts()}


def _run_seconds(cache: str, out: Path, *flags: str) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_CACHE_DIR": cache}
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "leaderboard", "run", "--out", str(out), "--no-progress", *flags],
        cwd=ROOT,
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return time.perf_counter() - start


def measure_default_run() -> dict[str, float | int]:
    """``spin-leaderboard run`` with an empty kernel cache, again with it full, and with ``--workers 1``."""
    with tempfile.TemporaryDirectory() as tmp:
        cache, runs = str(Path(tmp) / "numba"), Path(tmp)
        return {
            "default_run_cold_s": _run_seconds(cache, runs / "cold"),
            "default_run_warm_s": _run_seconds(cache, runs / "warm"),
            "default_run_workers1_s": _run_seconds(cache, runs / "one", "--workers", "1"),
        }


#: What ``--measure`` can re-measure, and the figures each gives.
MEASUREMENTS: dict[str, Callable[[], dict[str, float | int]]] = {
    "counts": measure_counts,
    "suite": measure_suite,
    "default_run": measure_default_run,
}


def record(figures: dict[str, Any], measured: dict[str, float | int], what: str, load_before: float) -> None:
    """Put ``measured`` into ``figures`` (rounded as the docs print them), with the date, machine and load.

    Args:
        figures: The figures file's contents, changed in place.
        measured: New values by figure name.
        what: The measurement's name in :data:`MEASUREMENTS` (for the command recorded).
        load_before: The 1-minute load average when the measurement started (the one after
            it includes the measurement's own processes: about 2 for the suite on 2 cores).
    """
    load_after = os.getloadavg()[0]
    stamp = (
        f"{datetime.date.today().isoformat()}, {os.cpu_count()} cores, "
        f"load average {load_before:.1f} before and {load_after:.1f} after"
    )
    for name, value in measured.items():
        entry = figures["figures"][name]
        entry["value"] = value if isinstance(value, int) else round(value, 1)
        entry["measured"] = stamp
        entry["command"] = f"python benchmarks/docs_figures.py --measure {what}"


def _save(figures: dict[str, Any]) -> None:
    tmp = FIGURES.with_name(f".{FIGURES.name}.tmp")
    tmp.write_text(json.dumps(figures, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    tmp.replace(FIGURES)


def main(argv: Iterable[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 naming what disagrees")
    parser.add_argument(
        "--measure",
        nargs="+",
        choices=sorted(MEASUREMENTS),
        default=[],
        metavar="WHAT",
        help=f"re-measure these figures ({', '.join(sorted(MEASUREMENTS))}), record them, write the docs",
    )
    args = parser.parse_args(None if argv is None else list(argv))
    figures = load()
    if args.check:
        problems = stale_places(figures)
        counts = measure_counts()
        problems += [
            f"docs/figures.json: {name} is {figures['figures'][name]['value']}, pytest collects {count} "
            "(python benchmarks/docs_figures.py --measure counts)"
            for name, count in counts.items()
            if figures["figures"][name]["value"] != count
        ]
        for line in problems:
            print(line, file=sys.stderr)
        return 1 if problems else 0
    for what in args.measure:
        print(f"measuring {what} …", file=sys.stderr, flush=True)
        load_before = os.getloadavg()[0]
        measured = MEASUREMENTS[what]()
        record(figures, measured, what, load_before)
        print("  " + ", ".join(f"{k} = {v:g}" for k, v in measured.items()), file=sys.stderr)
    if args.measure:
        _save(figures)
    for path in write_places(figures):
        print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
