"""Photograph the web leaderboard for the docs: ``docs/frames/site.png`` and ``site_phone.png``.

Runs the README's three commands (``spin-leaderboard run``, ``latency`` and ``verify --policy
spin``, at their defaults: about 75 s on 2 cores) into a temporary folder, or takes the
result folders given with ``--from``; builds their site with ``spin-leaderboard site``; and
loads it in Debian's chromium through Playwright (``executable_path``, so no browser is
downloaded; Playwright is in the ``dev`` extra): the top of the page at a laptop's 1,400 px
(``site.png``), and Table 1's first table at a phone's 400 px (``site_phone.png``).

Usage::

    python benchmarks/site_screenshot.py             # writes docs/frames/site.png, site_phone.png
    python benchmarks/site_screenshot.py --from results/run results/latency results/verify
    python benchmarks/site_screenshot.py --out /tmp/shots --chromium /usr/bin/chromium
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from playwright.sync_api import ViewportSize, sync_playwright

ROOT = Path(__file__).resolve().parents[1]
#: The README's commands, by the name of the folder each writes (the name of its section on the page).
STUDIES: dict[str, list[str]] = {
    "run": ["run"],
    "latency": ["latency"],
    "verify": ["verify", "--policy", "spin"],
}
#: ``(file name, viewport, what to show)``: ``None`` shows the top of the page, a selector scrolls to it.
SHOTS: tuple[tuple[str, ViewportSize, str | None], ...] = (
    ("site.png", {"width": 1400, "height": 900}, None),
    ("site_phone.png", {"width": 400, "height": 800}, "#run h3"),
)


def leaderboard(*args: str) -> None:
    """Run ``spin-leaderboard ARGS`` with this interpreter; its output is the progress shown."""
    print("$ spin-leaderboard " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "leaderboard", *args], check=True, cwd=ROOT)


def photograph(index: Path, out: Path, chromium: str) -> list[Path]:
    """Save each of :data:`SHOTS` of the page ``index`` into ``out``; returns their paths.

    Raises:
        RuntimeError: if the page logs an error (the site must load from disk cleanly).
    """
    written = []
    errors: list[str] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=["--headless", "--no-sandbox", "--disable-gpu"])
        for name, viewport, target in SHOTS:
            tab = browser.new_page(viewport=viewport)
            tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            tab.on("pageerror", lambda e: errors.append(str(e)))
            tab.goto(index.as_uri())
            tab.wait_for_load_state("load")
            if errors:
                raise RuntimeError(f"{index} logged errors in chromium: {errors}")
            if target is not None:
                tab.locator(target).first.evaluate("e => e.scrollIntoView()")
            path = out / name
            tab.screenshot(path=str(path))
            written.append(path)
            tab.close()
        browser.close()
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--from", dest="folders", nargs="+", type=Path, metavar="DIR", help="result folders (default: run the studies)"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "frames", help="where the PNGs go")
    parser.add_argument("--chromium", default="/usr/bin/chromium", help="the chromium executable to drive")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="spin-site-") as work:
        folders = args.folders
        if folders is None:
            folders = [Path(work) / name for name in STUDIES]
            for folder, command in zip(folders, STUDIES.values(), strict=True):
                leaderboard(*command, "--no-progress", "--out", str(folder))
        site = Path(work) / "site"
        leaderboard("site", "--from", *map(str, folders), "--out", str(site))
        for path in photograph(site / "index.html", args.out, args.chromium):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
