"""Settings shared by the whole suite: the ``slow`` tier, deterministic property tests, one Ray runtime.

``pytest -m "not slow"`` is the inner loop (see CONTRIBUTING.md); a test is marked ``slow``
when it takes more than a fraction of a second (end-to-end CLI runs, subprocess isolation,
Ray, training, browser). Property tests draw their examples from a seed derived from the
test's name (``derandomize``), so that a run gives the same result under any number of
xdist workers and in any order; ``HYPOTHESIS_PROFILE=explore`` draws fresh examples instead.
The tests that need Ray share one runtime (:func:`ray_runtime`), in one xdist group.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

try:
    from hypothesis import settings
except ImportError:  # an environment that runs a part of the suite without property tests (tests/benchmarl)
    pass
else:
    # No deadline: an example that first calls a compiled kernel waits for numba to compile it
    # (with an empty kernel cache, a fresh clone's first run), which says nothing about the code.
    settings.register_profile("deterministic", derandomize=True, database=None, print_blob=True, deadline=None)
    settings.register_profile("explore", derandomize=False, deadline=None)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))


# The tests' own helpers (tests/docs_blocks.py) are importable by name from any test module.
sys.path.insert(0, str(Path(__file__).resolve().parent))
# pytest caches its rewritten test modules as bytecode; where PYTHONDONTWRITEBYTECODE is set,
# every worker would rewrite and compile every test module again at each run.
sys.dont_write_bytecode = False


@pytest.fixture(scope="session")
def ray_modules(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder on the ``PYTHONPATH`` of :func:`ray_runtime`'s workers, for modules a Ray task imports."""
    return tmp_path_factory.mktemp("ray_modules")


@pytest.fixture(scope="session")
def _ray_session(ray_modules: Path) -> Iterator[None]:
    yield
    import ray

    if ray.is_initialized():
        ray.shutdown()


@pytest.fixture
def ray_runtime(_ray_session: None, ray_modules: Path) -> Any:
    """One local Ray runtime (2 CPUs) for the tests of the ``ray`` xdist group: started once, when first needed.

    Its workers are started by Ray's own daemons, which take the environment of the process that
    starts them: ``ray_modules`` is put on their ``PYTHONPATH`` then. A docs block that calls
    ``ray.init(..., ignore_reinit_error=True)`` joins it.
    """
    import ray

    if not ray.is_initialized():
        before = os.environ.get("PYTHONPATH")
        os.environ["PYTHONPATH"] = os.pathsep.join([str(ray_modules), *filter(None, [before])])
        try:
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        finally:
            if before is None:
                del os.environ["PYTHONPATH"]
            else:
                os.environ["PYTHONPATH"] = before
    return ray
