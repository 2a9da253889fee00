"""Every ```python block of README.md and docs/*.md runs as pasted, in a fresh process and an empty folder.

Each block's process is forked from one that has imported only third-party libraries (see
``PRELOAD``); the project's packages are imported by the block, as pasted.

A block that cannot run on its own (a file's excerpt, a script that needs arguments or another
environment) is marked on the line before its fence with ``<!-- fragment: why -->``; it is
reported with that reason and not run. A block that a test runs and checks is marked
``<!-- run by: tests/PATH.py::TEST -->`` (see ``tests/docs_blocks.py``), and that test must
exist and run it. Nothing else is left out: a block must exit with status 0 and print
something, so that a reader sees what it did.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from docs_blocks import BLOCKS, REPO, Block

#: A block that runs longer than this is a block to cut down, not a test to wait for.
BLOCK_TIMEOUT_S = 300

RUNNABLE = [block for block in BLOCKS if block.fragment is None and block.run_by is None]


def test_the_pages_have_python_blocks_and_every_fragment_says_why() -> None:
    run = [b.name for b in BLOCKS if b.fragment is None]  # here or by the test that names them
    assert len(run) >= 10, run
    fragments = {b.name: b.fragment for b in BLOCKS if b.fragment is not None}
    for name, reason in fragments.items():
        assert reason, f"{name}: a fragment marker needs its reason"
    # The fragments are few and each is named here, so that a new one is a decision, not a slip.
    assert len(fragments) <= 4, fragments


def test_every_block_run_by_a_test_names_a_test_that_runs_it() -> None:
    run_by = [block for block in BLOCKS if block.run_by is not None]
    assert run_by, "no block is marked run by a test"
    for block in run_by:
        path, _, name = block.run_by.partition("::")
        assert (REPO / path).is_file(), f"{block.name}: {path} does not exist"
        tree = ast.parse((REPO / path).read_text(encoding="utf-8"))
        tests = {node.name: node for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}
        assert name in tests, f"{block.name}: {path} has no test {name!r}"
        calls = [
            node
            for node in ast.walk(tests[name])
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "blocks_run_by"
        ]
        assert any(isinstance(call.args[0], ast.Constant) and call.args[0].value == block.run_by for call in calls), (
            f"{block.name}: {block.run_by} does not call blocks_run_by({block.run_by!r})"
        )


#: Third-party libraries the blocks import, loaded once by the process that forks each block's
#: process. Never the project's own packages: a block imports those itself, as pasted.
PRELOAD = (
    "numpy", "scipy.stats", "scipy.spatial", "numba", "matplotlib.pyplot", "gymnasium", "pettingzoo",
    "igraph", "torch", "tensordict", "torchrl.envs", "torchrl.modules", "tqdm",
)  # fmt: skip

#: Forks one fresh process per block from a process that has imported only ``PRELOAD``: the
#: block's own imports of the project run in its process, as they would for a reader (their
#: side effects, such as registering the env ids, included), and the seconds that torch and
#: its neighbours take to import are paid once per test session instead of once per block.
_FORK_SERVER = r"""
import importlib, json, os, runpy, signal, sys, traceback
for name in json.loads(sys.argv[1]):
    importlib.import_module(name)
print("ready", flush=True)
for line in sys.stdin:
    script, folder, out, err, timeout = json.loads(line)
    pid = os.fork()
    if pid == 0:
        os.setsid()
        os.chdir(folder)
        for fd, name in ((1, out), (2, err)):
            os.dup2(os.open(name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), fd)
        sys.stdin = open(os.devnull)
        sys.argv, sys.path[0] = [script], os.path.dirname(script)
        signal.alarm(timeout)
        code = 0
        try:
            runpy.run_path(script, run_name="__main__")
        except SystemExit as exit:
            code = exit.code if isinstance(exit.code, int) else (0 if exit.code is None else 1)
        except BaseException:
            traceback.print_exc()
            code = 1
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    _, status = os.waitpid(pid, 0)
    print(os.waitstatus_to_exitcode(status), flush=True)
"""


@pytest.fixture(scope="module")
def fork_server() -> Iterator[subprocess.Popen[str]]:
    env = {
        **os.environ,
        # This checkout, whatever the environment's install of spin-bench points at.
        "PYTHONPATH": os.pathsep.join([str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])]),
        "OMP_NUM_THREADS": "1",
        "MPLBACKEND": "Agg",
    }
    server = subprocess.Popen(
        [sys.executable, "-c", _FORK_SERVER, json.dumps(PRELOAD)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        env=env,
        text=True,
        cwd="/",
    )
    assert server.stdout is not None and server.stdout.readline().strip() == "ready"
    yield server
    server.kill()
    server.wait()


@pytest.mark.slow
@pytest.mark.xdist_group("docs_blocks")  # one fork server, on one worker
@pytest.mark.parametrize("block", RUNNABLE, ids=[b.name for b in RUNNABLE])
def test_the_block_runs_as_pasted(block: Block, tmp_path: Path, fork_server: subprocess.Popen[str]) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    script = tmp_path / "example.py"
    script.write_text(block.code, encoding="utf-8")
    assert fork_server.stdin is not None and fork_server.stdout is not None
    out, err = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    fork_server.stdin.write(json.dumps([str(script), str(folder), str(out), str(err), BLOCK_TIMEOUT_S]) + "\n")
    fork_server.stdin.flush()
    status = int(fork_server.stdout.readline())
    stdout, stderr = out.read_text(encoding="utf-8"), err.read_text(encoding="utf-8")
    assert status == 0, f"{block.name} failed with status {status}:\n{stderr[-4000:]}"
    assert stdout.strip(), f"{block.name} ran but printed nothing: print its result"
