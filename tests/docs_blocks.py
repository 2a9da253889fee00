"""The ```python blocks of README.md and docs/*.md, for the tests that run them.

A block is run in one of two ways, decided by a marker on the line before its fence:

- no marker: ``tests/test_docs_examples.py`` runs it as pasted, in a fresh process and an
  empty folder;
- ``<!-- run by: tests/PATH.py::TEST -->``: that test runs it as pasted (in the test's process,
  in an empty folder) and checks what it did (what an RLlib run trained, say), so the block runs once, with
  assertions, instead of twice;
- ``<!-- fragment: why -->``: it cannot run on its own (a file's excerpt, a script that needs
  another environment), and is reported with that reason.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("**/*.md"))]

_FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<lang>[\w+-]*)[ \t]*$")
_MARKER = re.compile(r"^\s*<!--\s*(?P<kind>fragment|run by):\s*(?P<text>.*?)\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    """One fenced block: where it is, its code, and its marker (``None``: the docs test runs it).

    Attributes:
        page: The page's path relative to the repository.
        line: The line of its opening fence (1-based).
        code: The block, dedented (a block may sit in a list item).
        fragment: Why it cannot run on its own, for a fragment.
        run_by: ``tests/PATH.py::TEST``, for a block that test runs.
    """

    page: str
    line: int
    code: str
    fragment: str | None = None
    run_by: str | None = None

    @property
    def name(self) -> str:
        return f"{self.page}:{self.line}"


def python_blocks(path: Path) -> list[Block]:
    """The ```python blocks of a Markdown page, with their markers."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks: list[Block] = []
    i = 0
    while i < len(lines):
        opening = _FENCE.match(lines[i])
        if not opening:
            i += 1
            continue
        end = next(j for j in range(i + 1, len(lines)) if lines[j].strip() == "```")
        if opening["lang"] == "python":
            before = next((lines[k] for k in range(i - 1, -1, -1) if lines[k].strip()), "")
            marker = _MARKER.match(before)
            code = textwrap.dedent("\n".join(lines[i + 1 : end])) + "\n"
            page = path.relative_to(REPO).as_posix()
            kind, text = (marker["kind"], marker["text"]) if marker else (None, None)
            blocks.append(
                Block(page, i + 1, code, text if kind == "fragment" else None, text if kind == "run by" else None)
            )
        i = end + 1
    return blocks


BLOCKS = [block for page in PAGES for block in python_blocks(page)]


def blocks_run_by(test: str) -> list[Block]:
    """The blocks whose marker names ``test`` (``tests/PATH.py::TEST``)."""
    return [block for block in BLOCKS if block.run_by == test]


def exec_block(block: Block, folder: Path) -> tuple[dict[str, Any], str]:
    """Run ``block`` as a script in ``folder`` in this process; its globals and what it printed.

    Args:
        block: The block to run.
        folder: An empty folder, its working directory while it runs.

    Returns:
        The block's module globals (so the caller can check what it built) and its standard output.
    """
    namespace: dict[str, Any] = {"__name__": "__main__", "__file__": str(folder / "example.py")}
    printed = io.StringIO()
    before = Path.cwd()
    os.chdir(folder)
    try:
        with contextlib.redirect_stdout(printed):
            exec(compile(block.code, block.name, "exec"), namespace)
    finally:
        os.chdir(before)
    return namespace, printed.getvalue()
