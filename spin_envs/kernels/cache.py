"""Whether numba's on-disk cache already holds compiled kernels, so that a first run can say it compiles.

Every kernel is compiled with ``cache=True``: numba writes it to the ``__pycache__`` folder
beside its module (to its per-user cache where that folder cannot be written, or under
``NUMBA_CACHE_DIR`` when that is set), and later processes load it instead of compiling. A cache entry is valid for the source it was compiled from; after an
edit or a numba upgrade the kernel compiles again.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from spin_envs.kernels.motion import integrate
from spin_envs.kernels.observe import observe
from spin_envs.kernels.points import nearest_points
from spin_envs.kernels.sequential import exclusion_sequential

#: The kernels of every world step (the other kernels compile only when a run needs them).
STEP_KERNELS = (integrate, exclusion_sequential, observe, nearest_points)


def cached(dispatchers: Iterable[Any]) -> bool | None:
    """Whether every one of ``dispatchers`` has an entry in numba's cache for its current source.

    Args:
        dispatchers: numba functions compiled with ``cache=True``.

    Returns:
        ``True`` when all are cached, ``False`` when one is not (its first call compiles it),
        ``None`` when this numba's cache cannot be read so (another layout, caching off).
    """
    for dispatcher in dispatchers:
        try:
            # numba has no public query; its index loader returns {} for a missing, stale or
            # other-version index, which is exactly "would compile".
            index = dispatcher._cache._cache_file._load_index()
        except Exception:
            return None
        if not index:
            return False
    return True


def step_kernels_cached() -> bool | None:
    """Whether the world step's kernels are in numba's cache (see :func:`cached`)."""
    return cached(STEP_KERNELS)
