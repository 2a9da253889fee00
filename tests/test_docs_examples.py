"""Every ```python block of README.md and docs/*.md runs as pasted, in a fresh process and an empty folder.

A block that cannot run on its own (a file's excerpt, a script that needs arguments or another
environment) is marked on the line before its fence with ``<!-- fragment: why -->``; it is
reported with that reason and not run. Nothing else is left out: a block must exit with status
0 and print something, so that a reader sees what it did.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("**/*.md"))]
#: A block that runs longer than this is a block to cut down, not a test to wait for.
BLOCK_TIMEOUT_S = 300

_FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<lang>[\w+-]*)[ \t]*$")
_FRAGMENT = re.compile(r"^\s*<!--\s*fragment:\s*(?P<reason>.*?)\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    """One fenced block: where it is, its code, and why it is a fragment (``None``: it runs)."""

    page: str
    line: int
    code: str
    fragment: str | None

    @property
    def name(self) -> str:
        return f"{self.page}:{self.line}"


def python_blocks(path: Path) -> list[Block]:
    """The ```python blocks of a Markdown page, dedented (a block may sit in a list item)."""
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
            marker = _FRAGMENT.match(before)
            code = textwrap.dedent("\n".join(lines[i + 1 : end])) + "\n"
            page = path.relative_to(REPO).as_posix()
            blocks.append(Block(page, i + 1, code, marker["reason"] if marker else None))
        i = end + 1
    return blocks


BLOCKS = [block for page in PAGES for block in python_blocks(page)]
RUNNABLE = [block for block in BLOCKS if block.fragment is None]


def test_the_pages_have_python_blocks_and_every_fragment_says_why() -> None:
    assert len(RUNNABLE) >= 10, [b.name for b in RUNNABLE]
    fragments = {b.name: b.fragment for b in BLOCKS if b.fragment is not None}
    for name, reason in fragments.items():
        assert reason, f"{name}: a fragment marker needs its reason"
    # The fragments are few and each is named here, so that a new one is a decision, not a slip.
    assert len(fragments) <= 4, fragments


@pytest.mark.slow
@pytest.mark.parametrize("block", RUNNABLE, ids=[b.name for b in RUNNABLE])
def test_the_block_runs_as_pasted(block: Block, tmp_path: Path) -> None:
    env = {
        **os.environ,
        # This checkout, whatever the environment's install of spin-bench points at.
        "PYTHONPATH": os.pathsep.join([str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])]),
        "OMP_NUM_THREADS": "1",
        "MPLBACKEND": "Agg",
    }
    script = tmp_path / "example.py"
    script.write_text(block.code, encoding="utf-8")
    done = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=BLOCK_TIMEOUT_S,
    )
    assert done.returncode == 0, f"{block.name} failed:\n{done.stderr[-4000:]}"
    assert done.stdout.strip(), f"{block.name} ran but printed nothing: print its result"
