"""The world's kernels on several threads: contiguous chunks of copies, one chunk per thread.

Every kernel of the world treats its copies independently (each copy has its own scratch
buffers and its own random stream), so running the serial kernel on ``T`` contiguous chunks
of the copy axis at once gives exactly what one call over all copies gives: the same
arithmetic in the same order for every copy, whatever ``T``. The chunked versions below are
compiled with numba's ``parallel=True`` and a ``prange`` over the chunks; each chunk is one
call of the serial kernel on views of the copy axis.

The number of threads is a property of the caller (:func:`using_threads`, which
:class:`~spin_envs.world.BatchedWorld` wraps around each reset and step), not a global: code
outside it, and one copy (``E = 1``), always runs the serial kernels and never starts numba's
thread pool. ``NUMBA_NUM_THREADS`` caps what can be asked for (numba's own rule).
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numba
import numpy as np
from numba import prange
from numpy.typing import NDArray

from spin_envs.kernels import contacts, faults, motion, points, sequential, stress
from spin_envs.kernels.observe import nearest_peers as serial_nearest_peers
from spin_envs.kernels.observe import observe as serial_observe

__all__ = [
    "AUTO_MIN_AGENT_COPIES",
    "AUTO_MIN_AGENT_PAIRS",
    "available_threads",
    "current_threads",
    "nearest_two",
    "resolve_threads",
    "using_threads",
]

FloatArray = NDArray[np.float64]

pjit = numba.njit(cache=True, nogil=True, parallel=True)

_state = threading.local()
# numba's default threading layer (workqueue) aborts the process when two Python threads
# launch parallel kernels at once: chunked launches take turns.
_launch = threading.Lock()
# How many using_threads() blocks are open in any thread (see _install).
_open_blocks = [0]
_blocks_lock = threading.Lock()


def available_threads() -> int:
    """The most threads a world may use: numba's ``NUMBA_NUM_THREADS`` (by default the machine's cores)."""
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # numba sets it at import


def current_threads() -> int:
    """The threads the kernels called from this thread use now (1 outside :func:`using_threads`)."""
    return int(getattr(_state, "threads", 1))


@contextmanager
def using_threads(threads: int) -> Iterator[None]:
    """Run the kernels called inside on ``threads`` threads (chunks of copies); restores what was before.

    Args:
        threads: ``1 <= threads <= available_threads()``.
    """
    if not 1 <= threads <= available_threads():
        raise ValueError(f"threads={threads!r} is invalid: expected an integer in [1, {available_threads()}]")
    before = current_threads()
    _state.threads = threads
    with _blocks_lock:
        _open_blocks[0] += 1
        if _open_blocks[0] == 1:
            _install(threaded=True)
    # numba's own thread count is per calling thread too; touch it only when threads are used,
    # so that serial code never starts numba's thread pool.
    if threads > 1:
        _choose_threading_layer()
    numba_before = numba.get_num_threads() if threads > 1 else None
    if numba_before is not None:
        numba.set_num_threads(threads)
    try:
        yield
    finally:
        _state.threads = before
        with _blocks_lock:
            _open_blocks[0] -= 1
            if _open_blocks[0] == 0:
                _install(threaded=False)
        if numba_before is not None:
            numba.set_num_threads(numba_before)


#: Auto mode, with an OpenMP or TBB threading layer (``NUMBA_THREADING_LAYER``), uses every
#: available thread from this many agent-copies ``E × N`` on: below it a step is too short for
#: the threads' start-up to pay.
AUTO_MIN_AGENT_COPIES = 8192
#: Auto mode, with numba's own work queue (the default here, see :func:`using_threads`), uses
#: every available thread from this many agent pairs ``E × N²`` on: its launches cost more, so
#: only copies with many agents pay for them.
AUTO_MIN_AGENT_PAIRS = 1_000_000


def _fast_layer() -> bool:
    """Whether numba's threads run (or will run) on an OpenMP or TBB layer rather than the work queue."""
    try:
        return numba.threading_layer() in ("omp", "tbb")
    except ValueError:  # not started yet: the layer asked for, if any
        return os.environ.get("NUMBA_THREADING_LAYER", "").lower() in ("omp", "tbb", "threadsafe")


def resolve_threads(threads: int | None, copies: int, agents: int) -> int:
    """The threads a world of ``copies`` copies of ``agents`` agents steps on.

    Args:
        threads: ``None`` (auto: :func:`available_threads` from :data:`AUTO_MIN_AGENT_PAIRS`
            agent pairs on with numba's work queue, from :data:`AUTO_MIN_AGENT_COPIES`
            agent-copies on with an OpenMP or TBB layer; else 1) or an integer in
            ``[1, available_threads()]``.
        copies: ``E``; more threads than copies are never used.
        agents: ``N``.
    """
    most = available_threads()
    if threads is None:
        big = copies * agents >= AUTO_MIN_AGENT_COPIES if _fast_layer() else copies * agents**2 >= AUTO_MIN_AGENT_PAIRS
        wanted = most if copies >= 2 and big else 1
    elif isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or not 1 <= threads <= most:
        raise ValueError(
            f"threads={threads!r} is invalid: expected None (auto) or an integer in [1, {most}] "
            "(NUMBA_NUM_THREADS caps it)"
        )
    else:
        wanted = int(threads)
    return max(1, min(wanted, copies))


def _choose_threading_layer() -> None:
    """Start numba's threads with its own work queue unless something chose a layer already.

    numba's OpenMP layer and torch share one OpenMP runtime, so numba setting its thread count
    would change torch's (and with it the caller's training results); the work-queue layer
    touches nothing outside numba. ``NUMBA_THREADING_LAYER``, or numba threads started earlier
    by other code, take precedence.
    """
    try:
        numba.threading_layer()  # raises until numba's threads have started
    except ValueError:
        if numba.config.THREADING_LAYER == "default" and "NUMBA_THREADING_LAYER" not in os.environ:  # type: ignore[attr-defined]
            numba.config.THREADING_LAYER = "workqueue"  # type: ignore[attr-defined]


def _chunks(copies: int) -> int:
    threads = current_threads()
    return min(threads, copies) if threads > 1 else 1


# ----------------------------------------------------------------- chunked kernels
@pjit
def _integrate_chunks(pos, vel, act, retention, gain, max_speed, side, wall_bounce, chunks):  # pragma: no cover
    e = pos.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        motion.integrate(pos[lo:hi], vel[lo:hi], act[lo:hi], retention, gain, max_speed, side, wall_bounce)


@pjit
def _vectorized_chunks(pos, vel, gap, factor, side, wall_bounce, sweeps, chunks):  # pragma: no cover
    e = pos.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        motion.exclusion_vectorized(pos[lo:hi], vel[lo:hi], gap, factor, side, wall_bounce, sweeps)


@pjit
def _sequential_chunks(pos, vel, gap, factor, side, sweeps, grid, chunks):  # pragma: no cover
    e = pos.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        sequential.exclusion_sequential(pos[lo:hi], vel[lo:hi], gap, factor, side, sweeps, grid)


@pjit
def _peers_chunks(pos, radius, k, side, index, mask, grid, chunks):  # pragma: no cover
    e = pos.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        serial_nearest_peers(pos[lo:hi], radius, k, side, index[lo:hi], mask[lo:hi], grid)


@pjit
def _observe_chunks(pos, vel, tgt, radius, k, side, shift, obs, grid, chunks):  # pragma: no cover
    e = pos.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        # An empty shift (no liar, shape (0, 0, 2)) stays empty in every chunk.
        serial_observe(pos[lo:hi], vel[lo:hi], tgt[lo:hi], radius, k, side, shift[lo:hi], obs[lo:hi], grid)


@pjit
def _stress_chunks(obs, keys, counters, kind, level, peer_start, mask_start, low, high, chunks):  # pragma: no cover
    e = obs.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        stress.stress_observations(
            obs[lo:hi], keys[lo:hi], counters[lo:hi], kind, level, peer_start, mask_start, low, high
        )


@pjit
def _contacts_chunks(pos, threshold, reach, side, overlaps, walls, grid, chunks):  # pragma: no cover
    e = pos.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        contacts.body_contacts(pos[lo:hi], threshold, reach, side, overlaps[lo:hi], walls[lo:hi], grid)


@pjit
def _nearest_points_chunks(pos, pts, dist, owner, chunks):  # pragma: no cover
    e = pos.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        points.nearest_points(pos[lo:hi], pts[lo:hi], dist[lo:hi], owner[lo:hi])


@pjit
def _nearest_two_chunks(pts, pos, first, second, owner, chunks):  # pragma: no cover
    e = pos.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        points.nearest_two_into(pts, pos[lo:hi], first[lo:hi], second[lo:hi], owner[lo:hi])


@pjit
def _hold_chunks(act, vel, failed_at, stuck_at, t_next, chunks):  # pragma: no cover
    e = act.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        faults.hold_faulty(act[lo:hi], vel[lo:hi], failed_at[lo:hi], stuck_at[lo:hi], t_next[lo:hi])


@pjit
def _links_chunks(obs, keys, counters, rate, peer_start, mask_start, chunks):  # pragma: no cover
    e = obs.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        faults.lose_links(obs[lo:hi], keys[lo:hi], counters[lo:hi], rate, peer_start, mask_start)


@pjit
def _failed_chunks(obs, failed_at, t, chunks):  # pragma: no cover
    e = obs.shape[0]
    for c in prange(chunks):
        lo, hi = c * e // chunks, (c + 1) * e // chunks
        faults.zero_failed(obs[lo:hi], failed_at[lo:hi], t[lo:hi])


# ------------------------------------------------------------------ dispatch
def _threaded(
    serial: Any, chunked: Any, copies_arg: int = 0, chunkable: Callable[..., bool] | None = None
) -> Callable[..., None]:
    """The dispatcher of one kernel: ``chunked`` on the caller's threads when it asked for some, else ``serial``.

    Args:
        serial: The serial kernel; the dispatcher takes its arguments and returns nothing.
        chunked: Its chunked version, which takes the same arguments and then the chunk count.
        copies_arg: The argument whose leading axis is the copies.
        chunkable: Whether the arguments may be chunked at all (default: always); otherwise
            the serial kernel runs (and refuses them with its own message).
    """

    def run(*args: Any) -> None:
        chunks = _chunks(args[copies_arg].shape[0])
        if chunks > 1 and (chunkable is None or chunkable(*args)):
            with _launch:
                chunked(*args, chunks)
        else:
            serial(*args)

    run.__name__ = serial.__name__
    run.__doc__ = f":func:`{serial.__module__}.{serial.__name__}` on the caller's threads."
    return run


def _finite_side(pos: Any, vel: Any, gap: float, factor: float, side: float, sweeps: int, grid: Any = None) -> bool:
    return bool(0.0 < side < np.inf)


_nearest_two_into = _threaded(points.nearest_two_into, _nearest_two_chunks, copies_arg=1)


def nearest_two(pts: FloatArray, positions: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Squared distances from each point to its nearest and second-nearest agent, and the nearest's index.

    Args:
        pts: ``(P, 2)`` query points.
        positions: ``(E, N, 2)`` agents.

    Returns:
        ``(first, second, owner)``, each ``(E, P)``; ties go to the lower agent index;
        ``second`` is ``inf`` for a single agent.
    """
    e, p = positions.shape[0], pts.shape[0]
    first, second = np.empty((e, p)), np.empty((e, p))
    owner = np.empty((e, p), np.int64)
    points_c = np.ascontiguousarray(pts, dtype=np.float64)
    _nearest_two_into(points_c, np.ascontiguousarray(positions, dtype=np.float64), first, second, owner)
    return first, second, owner


# ------------------------------------------------------------------ install
# The package's names (``spin_envs.kernels.integrate`` …), which the rest of the package looks
# up at each call: the serial kernels while no using_threads() block is open anywhere (a
# single env's step then pays nothing for threads), the dispatchers above while one is (they
# still run serially for a caller in another Python thread, which has no block of its own).
_SERIAL: dict[str, Any] = {
    "integrate": motion.integrate,
    "exclusion_vectorized": motion.exclusion_vectorized,
    "exclusion_sequential": sequential.exclusion_sequential,
    "nearest_peers": serial_nearest_peers,
    "observe": serial_observe,
    "stress_observations": stress.stress_observations,
    "nearest_points": points.nearest_points,
    "body_contacts": contacts.body_contacts,
    "hold_faulty": faults.hold_faulty,
    "lose_links": faults.lose_links,
    "zero_failed": faults.zero_failed,
}
_CHUNKED: dict[str, Any] = {
    "integrate": _integrate_chunks,
    "exclusion_vectorized": _vectorized_chunks,
    "exclusion_sequential": _sequential_chunks,
    "nearest_peers": _peers_chunks,
    "observe": _observe_chunks,
    "stress_observations": _stress_chunks,
    "nearest_points": _nearest_points_chunks,
    "body_contacts": _contacts_chunks,
    "hold_faulty": _hold_chunks,
    "lose_links": _links_chunks,
    "zero_failed": _failed_chunks,
}
_THREADED: dict[str, Any] = {
    name: _threaded(kernel, _CHUNKED[name], chunkable=_finite_side if name == "exclusion_sequential" else None)
    for name, kernel in _SERIAL.items()
}


def _install(threaded: bool) -> None:
    package = sys.modules["spin_envs.kernels"]
    for name, kernel in (_THREADED if threaded else _SERIAL).items():
        setattr(package, name, kernel)
