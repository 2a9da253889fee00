"""SPIN's repulsion field ``rep_i = Σ_{j≠i} (x_i − x_j)·exp(−d_ij/ℓ)/max(d_ij, 1)`` at any N.

Three evaluations of the same sum, chosen by size and density:

* ``dense``: all pairs, exact (small N; what the prototype computes);
* ``pairs``: KD-tree pairs within ``10ℓ`` (a dropped term is below ``e^{-10}``), for
  sparse swarms;
* ``mesh``: a particle–mesh split for large, dense swarms: pairs closer than ``near``
  exactly, with a smoothstep hand-over between ``near/2`` and ``near``; the smooth far
  part by cloud-in-cell deposit on a grid of spacing ``h``, an FFT convolution with the
  far kernel, and cloud-in-cell interpolation back. Measured against the exact sum at
  N = 10,000 (10× the paper's density) with ``near = 45, h = 3``: max error 0.027
  against a median ``‖rep‖`` of 1.7.
"""

from __future__ import annotations

import math
from typing import Literal

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.signal import fftconvolve
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
Method = Literal["auto", "dense", "pairs", "mesh"]

DENSE_MAX = 2048


def _weights(r: FloatArray, length: float) -> tuple[FloatArray, FloatArray]:
    """Kernel weights ``exp(-d / length) / max(d, 1)`` and distances ``d`` of offsets ``r (..., 2)``, both ``(...)``."""
    d = np.sqrt(np.einsum("...k,...k->...", r, r))
    return np.exp(-d / length) / np.maximum(d, 1.0), d


def _handover(d: FloatArray, near: float) -> FloatArray:
    """Smoothstep from 0 (``d ≤ near/2``) to 1 (``d ≥ near``): the far kernel's share."""
    t = np.clip((d - near / 2.0) / (near / 2.0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _pair_sum(x: FloatArray, radius: float, length: float, near: float | None) -> FloatArray:
    n = len(x)
    out = np.zeros((n, 2))
    pairs = cKDTree(x).query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return out
    diff = x[pairs[:, 0]] - x[pairs[:, 1]]
    w, d = _weights(diff, length)
    if near is not None:
        w = w * (1.0 - _handover(d, near))
    term = diff * w[:, None]
    for axis in range(2):
        out[:, axis] = np.bincount(pairs[:, 0], term[:, axis], n) - np.bincount(pairs[:, 1], term[:, axis], n)
    return out


def repulsion_dense(x: FloatArray, length: float) -> FloatArray:
    """All pairs, exact: ``(N, 2)``."""
    return _all_pairs(np.ascontiguousarray(x, dtype=np.float64), float(length))


@numba.njit(cache=True, nogil=True)
def _all_pairs(x: FloatArray, length: float) -> FloatArray:  # pragma: no cover - compiled
    """``rep_i = Σ_{j≠i} (x_i − x_j)·w_ij`` over the pairs ``i < j``, each weight computed once.

    Compiled: at N = 10 the numpy form's per-call overhead is the whole cost, at N = 1,000
    its ``(N, N)`` temporaries are; each row is summed in index order.
    """
    n = len(x)
    out = np.zeros((n, 2))
    for i in range(n):
        for j in range(i + 1, n):
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            d = math.sqrt(dx * dx + dy * dy)
            w = math.exp(d / -length) / max(d, 1.0)
            out[i, 0] += w * dx
            out[i, 1] += w * dy
            out[j, 0] -= w * dx
            out[j, 1] -= w * dy
    return out


def repulsion_mesh(x: FloatArray, length: float, near: float = 45.0, spacing: float = 3.0) -> FloatArray:
    """Particle–mesh evaluation (see the module docstring): ``(N, 2)``."""
    out = _pair_sum(x, near, length, near)
    origin = x.min(axis=0) - spacing
    g = (x - origin) / spacing
    i0 = np.floor(g).astype(np.intp)
    f = g - i0
    shape = tuple(int(s) for s in i0.max(axis=0) + 3)
    corners = [
        ((1 - f[:, 0]) * (1 - f[:, 1]), 0, 0),
        (f[:, 0] * (1 - f[:, 1]), 1, 0),
        ((1 - f[:, 0]) * f[:, 1], 0, 1),
        (f[:, 0] * f[:, 1], 1, 1),
    ]
    flat = [np.ravel_multi_index((i0[:, 0] + dx, i0[:, 1] + dy), shape) for _, dx, dy in corners]
    density = np.zeros(shape[0] * shape[1])
    for (w, _, _), idx in zip(corners, flat, strict=True):
        density += np.bincount(idx, w, density.size)
    density = density.reshape(shape)
    k = int(math.ceil(10.0 * length / spacing))
    off = np.arange(-k, k + 1) * spacing
    r = np.stack(np.meshgrid(off, off, indexing="ij"), axis=-1)
    w, d = _weights(r, length)
    w = w * _handover(d, near)
    for axis in range(2):
        field = fftconvolve(density, r[..., axis] * w, mode="same").ravel()
        for (cw, _, _), idx in zip(corners, flat, strict=True):
            out[:, axis] += cw * field[idx]
    return out


def repulsion(x: FloatArray, length: float = 15.0, method: Method = "auto", cutoff: float | None = None) -> FloatArray:
    """The repulsion field ``(N, 2)`` of positions ``x`` ``(N, 2)``.

    Args:
        x: Positions.
        length: Decay length ``ℓ``.
        method: ``"auto"`` picks ``dense`` for ``N ≤ 2048``, else ``pairs`` when a
            sensing disc of radius ``10ℓ`` holds ≤ 128 agents on average, else ``mesh``.
        cutoff: With ``method="pairs"``, the pair radius (default ``10ℓ``).
    """
    n = len(x)
    if method == "auto":
        if n <= DENSE_MAX:
            method = "dense"
        else:
            extent = np.ptp(x, axis=0)
            area = max(float(extent[0] * extent[1]), 1.0)
            method = "pairs" if math.pi * (10 * length) ** 2 * n / area <= 128 else "mesh"
    if method == "dense":
        return repulsion_dense(x, length)
    if method == "pairs":
        return _pair_sum(x, cutoff if cutoff is not None else 10.0 * length, length, None)
    if method == "mesh":
        return repulsion_mesh(x, length)
    raise ValueError(f"method={method!r} is invalid: expected 'auto', 'dense', 'pairs' or 'mesh'")
