"""Compiled kernels of the world core: one call advances every copy of a batched world.

Every kernel takes stacked arrays with a leading copy axis ``E`` — positions and velocities
``(E, N, 2)`` float64, actions ``(E, N, 5)`` float64 — and loops over copies and agents in
compiled code (numba, no ``fastmath``: the arithmetic is IEEE double, in the same order as
the plain Python loops in ``tests/envs``, so results are reproducible bit for bit).

Neighbourhoods: small swarms (``N <= DENSE_MAX``) scan every pair; larger ones bin agents
into a uniform grid of cells at least one query radius wide (a counting sort, linear in
``N``) and scan the 3 × 3 cells around each agent. Both give the same result: every
neighbour search breaks ties by agent index. The sequential exclusion and the peer search
take the choice as their ``grid`` argument (:func:`~spin_envs.kernels.grid.grid_for`), so
that a run of small swarms compiles them without the grid's code.

Modules: :mod:`~spin_envs.kernels.grid` (the cell grid and the compile settings),
:mod:`~spin_envs.kernels.motion` (velocity update, wall bounce, the vectorized exclusion),
:mod:`~spin_envs.kernels.sequential` (the prototype's pair-by-pair exclusion),
:mod:`~spin_envs.kernels.observe` (peer search and observations),
:mod:`~spin_envs.kernels.points` (nearest targets, the action check, lattice owners),
:mod:`~spin_envs.kernels.contacts` (overlapping peers and wall contacts, for the safety penalties),
:mod:`~spin_envs.kernels.stress` (observation noise and dropout),
:mod:`~spin_envs.kernels.faults` (fault draws, stalled actuators, lost links, failed rows) and
:mod:`~spin_envs.kernels.parallel` (all of them on several threads, chunks of copies).

The names exported here are the ones the rest of the package calls (looked up at each call):
the serial kernels, replaced by their threaded dispatchers while a
:func:`~spin_envs.kernels.parallel.using_threads` block is open, so that each runs on the
threads its caller asked for (one by default), with results bit-identical for any count.
"""

from spin_envs.kernels.contacts import body_contacts
from spin_envs.kernels.faults import (
    NEVER,
    draw_onsets,
    draw_shifts,
    hold_faulty,
    lose_links,
    survivor_mean,
    zero_failed,
)
from spin_envs.kernels.grid import DENSE_MAX, grid_for
from spin_envs.kernels.motion import exclusion_vectorized, integrate
from spin_envs.kernels.observe import nearest_peers, observe
from spin_envs.kernels.parallel import available_threads, current_threads, nearest_two, resolve_threads, using_threads
from spin_envs.kernels.points import action_status, nearest_points
from spin_envs.kernels.sequential import PUSH_TOLERANCE, exclusion_sequential
from spin_envs.kernels.stress import stress_observations

__all__ = [
    "DENSE_MAX",
    "body_contacts",
    "grid_for",
    "NEVER",
    "PUSH_TOLERANCE",
    "action_status",
    "draw_onsets",
    "draw_shifts",
    "available_threads",
    "current_threads",
    "exclusion_sequential",
    "exclusion_vectorized",
    "hold_faulty",
    "integrate",
    "lose_links",
    "nearest_peers",
    "nearest_points",
    "nearest_two",
    "observe",
    "resolve_threads",
    "stress_observations",
    "survivor_mean",
    "zero_failed",
    "using_threads",
]
