"""SPIN's per-agent stages 3, 4, 8 and 9 as compiled kernels, one call per stage.

Each stage is a handful of formulas per agent on rows of five numbers. Written as numpy
expressions they cost some twenty array operations a stage, and at the paper's N = 10 the
per-call overhead of those operations, not the arithmetic, is the step's cost; compiled, a
stage is one call whatever N. The arithmetic is IEEE double (numba, no ``fastmath``) in the
order of the formulas in the docstrings; ``tests/policies/test_spin_kernels.py`` checks
each kernel against the numpy form of its formulas to 1e-12.

Shapes: ``N`` agents; behaviour rows ``[N, S, E, W, pin]`` of 5; signals ``s`` ``(N, 2)``;
``dir(s) = [s_y⁺, s_y⁻, s_x⁺, s_x⁻] / Σ`` (uniform 0.25 where ``Σ ≤ 1e−12``), as
:func:`spin_policies.base.direction_weights`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
CArray = NDArray[np.complex128]

_jit = numba.njit(cache=True, nogil=True)
_inline = numba.njit(cache=True, nogil=True, inline="always")


@_inline
def _direction(sx: float, sy: float) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """``dir(s)`` of one signal: ``(N, S, E, W)`` weights."""
    n, so, e, w = max(sy, 0.0), max(-sy, 0.0), max(sx, 0.0), max(-sx, 0.0)
    total = n + so + e + w
    if total > 1e-12:
        return n / total, so / total, e / total, w / total
    return 0.25, 0.25, 0.25, 0.25


@_jit
def reweight(amplitudes: CArray, nu: FloatArray, gamma: float, dt: float) -> CArray:  # pragma: no cover - compiled
    """Stage 4: ``a ← a ⊙ exp((min(√(ν/max(|a|², 1e−8)), γ) − 1)·Δt)``, renormalised per agent.

    Args:
        amplitudes: ``(N, d)`` complex current amplitudes.
        nu: ``(N, d)`` target behaviour distribution.
        gamma: Ratio cap ``γ``.
        dt: Step ``Δt``.

    Returns:
        ``(N, d)`` unit-norm amplitudes; a row whose norm fell below 1e−8 becomes uniform ``1/√5``.
    """
    n, d = amplitudes.shape
    out = np.empty((n, d), dtype=np.complex128)
    for i in range(n):
        total = 0.0
        for k in range(d):
            z = amplitudes[i, k]
            mu = z.real * z.real + z.imag * z.imag
            z = z * math.exp((min(math.sqrt(nu[i, k] / max(mu, 1e-8)), gamma) - 1.0) * dt)
            out[i, k] = z
            total += z.real * z.real + z.imag * z.imag
        norm = math.sqrt(total)
        for k in range(d):
            if norm < 1e-8:
                out[i, k] = 1.0 / math.sqrt(5.0)
            else:
                out[i, k] = out[i, k] / norm
    return out


@_jit
def coverage_modulation(nu: FloatArray, s: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """Stage 3: ``[(1 − pin)·(0.25·ν[:4]/max(Σν[:4], 1e−12) + 0.75·dir(s)), pin]``.

    ``pin = clip(0.07 + 0.10·exp(−‖s‖/10), 0.07, 0.17)``.

    Args:
        nu: ``(N, 5)`` mapper output.
        s: ``(N, 2)`` signal.

    Returns:
        ``(N, 5)`` the modulated target distribution.
    """
    out = np.empty((len(nu), 5))
    for i in range(len(nu)):
        sx, sy = s[i, 0], s[i, 1]
        pin = min(max(0.07 + 0.10 * math.exp(math.hypot(sx, sy) / -10.0), 0.07), 0.17)
        card = max(nu[i, 0] + nu[i, 1] + nu[i, 2] + nu[i, 3], 1e-12)
        direction = _direction(sx, sy)
        for k in range(4):
            out[i, k] = (1.0 - pin) * (0.25 * (nu[i, k] / card) + 0.75 * direction[k])
        out[i, 4] = pin
    return out


@_jit
def coverage_post_modulation(
    p: FloatArray, coherence: FloatArray, degree: NDArray[np.intp], s: FloatArray
) -> FloatArray:  # pragma: no cover - compiled
    """Stage 8: coherence- and crowding-driven blend of ``P``'s cardinals towards ``dir(s)``.

    With ``coh = coherence/20`` and ``crowd = 1 − exp(−degree/2)``:
    ``blend = clip(0.24 + 0.34·coh + 0.22·crowd, 0.24, 0.82)``,
    ``pin = P_pin·(1 − clip(0.08 + 0.24·coh + 0.22·crowd, 0, 0.65))``, and the row is
    ``[(1 − pin)·((1 − blend)·P[:4]/max(ΣP[:4], 1e−12) + blend·dir(s)), pin]``.

    Args:
        p: ``(N, 5)`` ``|a|²``.
        coherence: ``(N,)`` ``Σ_{s≠t} |ρ_st|`` of each agent's density.
        degree: ``(N,)`` degrees in the interaction graph.
        s: ``(N, 2)`` signal.

    Returns:
        ``(N, 5)`` the modulated behaviour weights.
    """
    out = np.empty((len(p), 5))
    for i in range(len(p)):
        coh = coherence[i] / 20.0
        crowd = 1.0 - math.exp(degree[i] / -2.0)
        blend = min(max(0.24 + 0.34 * coh + 0.22 * crowd, 0.24), 0.82)
        pin = p[i, 4] * (1.0 - min(max(0.08 + 0.24 * coh + 0.22 * crowd, 0.0), 0.65))
        card = max(p[i, 0] + p[i, 1] + p[i, 2] + p[i, 3], 1e-12)
        direction = _direction(s[i, 0], s[i, 1])
        for k in range(4):
            out[i, k] = (1.0 - pin) * ((1.0 - blend) * (p[i, k] / card) + blend * direction[k])
        out[i, 4] = pin
    return out


@_jit
def action_map(p: FloatArray, s: FloatArray, mix: float) -> FloatArray:  # pragma: no cover - compiled
    """Stage 9: behaviour weights and the signal direction → actions ``[hold, left, right, down, up]``.

    ``P = max(p, 1e−6)/Σ``, ``d = s/‖s‖`` (0 where ``‖s‖ ≤ 1e−8``),
    ``m_x = mix·(P_E − P_W) + (1 − mix)·d_x``, ``m_y = mix·(P_N − P_S) + (1 − mix)·d_y``,
    ``conf = clip(0.25 + 0.55·max P[:4] + 0.20·min(‖s‖/40, 1), 0.2, 0.95)``; the action is
    ``[P_pin, (−t_x)⁺, t_x⁺, (−t_y)⁺, t_y⁺]`` with ``t = tanh(m)·conf``, inside ``[0, 1]``.

    Args:
        p: ``(N, 5)`` behaviour weights over ``[N, S, E, W, pin]``.
        s: ``(N, 2)`` signal.
        mix: Weight of the behaviours against the raw signal direction.

    Returns:
        ``(N, 5)`` actions.
    """
    out = np.empty((len(p), 5))
    for i in range(len(p)):
        total = 0.0
        for k in range(5):
            out[i, k] = max(p[i, k], 1e-6)
            total += out[i, k]
        pn, ps, pe, pw, pp = (
            out[i, 0] / total,
            out[i, 1] / total,
            out[i, 2] / total,
            out[i, 3] / total,
            out[i, 4] / total,
        )
        norm = math.hypot(s[i, 0], s[i, 1])
        dx, dy = (s[i, 0] / norm, s[i, 1] / norm) if norm > 1e-8 else (0.0, 0.0)
        conf = min(max(0.25 + 0.55 * max(pn, ps, pe, pw) + 0.20 * min(norm / 40.0, 1.0), 0.2), 0.95)
        tx = math.tanh(mix * (pe - pw) + (1.0 - mix) * dx) * conf
        ty = math.tanh(mix * (pn - ps) + (1.0 - mix) * dy) * conf
        out[i, 0] = pp
        out[i, 1] = max(-tx, 0.0)
        out[i, 2] = max(tx, 0.0)
        out[i, 3] = max(-ty, 0.0)
        out[i, 4] = max(ty, 0.0)
    return out


@_jit
def product_coherence(amplitudes: CArray) -> FloatArray:  # pragma: no cover - compiled
    """``Σ_{s≠t} |a_s||a_t| = (Σ|a_s|)² − Σ|a_s|²`` ``(N,)``: the coherence of ``|a⟩⟨a|``, unformed."""
    out = np.empty(len(amplitudes))
    for i in range(len(amplitudes)):
        total = 0.0
        square = 0.0
        for k in range(amplitudes.shape[1]):
            r = abs(amplitudes[i, k])
            total += r
            square += r * r
        out[i] = total * total - square
    return out
