"""Settings shared by the whole suite: the ``slow`` tier and deterministic property tests.

``pytest -m "not slow"`` is the inner loop (see CONTRIBUTING.md); a test is marked ``slow``
when it takes more than a fraction of a second (end-to-end CLI runs, subprocess isolation,
Ray, training, browser). Property tests draw their examples from a seed derived from the
test's name (``derandomize``), so that a run gives the same result under any number of
xdist workers and in any order; ``HYPOTHESIS_PROFILE=explore`` draws fresh examples instead.
"""

from __future__ import annotations

import os

try:
    from hypothesis import settings
except ImportError:  # an environment that runs a part of the suite without property tests (tests/benchmarl)
    pass
else:
    settings.register_profile("deterministic", derandomize=True, database=None, print_blob=True)
    settings.register_profile("explore", derandomize=False)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))
