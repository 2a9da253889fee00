"""Reconciliation kernels of SPIN (stage 7): density projection and the trace-distance median.

An agent that belongs to several cliques receives one one-site density from each; these
kernels reconcile them into one density by the Weiszfeld iteration for the geometric
median under the trace distance, and turn the result back into amplitudes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

CArray = NDArray[np.complex128]
FArray = NDArray[np.float64]


def _herm(x: CArray) -> CArray:
    return 0.5 * (x + np.conj(np.swapaxes(x, -1, -2)))


def _check_square(name: str, value: ArrayLike) -> CArray:
    arr = np.asarray(value, dtype=np.complex128)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2] or arr.shape[-1] == 0:
        raise ValueError(f"{name} must have shape (..., d, d) with d >= 1, got {arr.shape}")
    return arr


def project_psd_unit_trace(rho: ArrayLike) -> CArray:
    """Project onto density matrices: Hermitise, clip negative eigenvalues, rescale to trace 1.

    This is the contract's projection (not the Frobenius-nearest point, which would shift the
    eigenvalues onto the simplex). A matrix with no positive eigenvalue maps to ``I / d``.

    Args:
        rho: (..., d, d) complex matrices, batched over leading dimensions.

    Returns:
        (..., d, d) Hermitian PSD unit-trace matrices.
    """
    arr = _check_square("rho", rho)
    evals, evecs = np.linalg.eigh(_herm(arr))
    evals = np.clip(evals, 0.0, None)
    total = evals.sum(axis=-1, keepdims=True)
    ok = total > np.finfo(np.float64).tiny
    evals = np.where(ok, evals / np.where(ok, total, 1.0), 1.0 / arr.shape[-1])
    return _herm(np.matmul(evecs * evals[..., None, :], np.conj(np.swapaxes(evecs, -1, -2))))


def trace_distance(a: ArrayLike, b: ArrayLike) -> FArray:
    """Trace distance ``½·||a - b||_1`` of Hermitian matrices, broadcast over leading dims.

    Args:
        a: (..., d, d) Hermitian matrices.
        b: (..., d, d) Hermitian matrices, broadcastable against ``a``.

    Returns:
        (...) real distances.
    """
    diff = _check_square("a", a) - _check_square("b", b)
    return 0.5 * np.sum(np.abs(np.linalg.eigvalsh(_herm(diff))), axis=-1)


def reconcile_batched(
    rho_cliques: ArrayLike,
    amplitudes: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    max_iter: int = 24,
    tol: float = 1e-6,
    weight_floor: float = 1e-6,
) -> CArray:
    """Trace-distance geometric median (Weiszfeld) of each agent's clique densities.

    Per agent: ``rho`` starts at ``|a><a| / ||a||²`` (``I / d`` if ``a = 0``); every clique
    density is projected (:func:`project_psd_unit_trace`); then, for up to ``max_iter``
    iterations: stop if ``max_c D_c <= tol`` with ``D_c = ½||rho - rho_c||_1``; otherwise
    ``w_c = 1 / max(D_c, weight_floor)``, ``rho' = proj(sum w_c rho_c / sum w_c)``, accept
    ``rho'`` and stop if ``½||rho' - rho||_1 <= tol``. An agent with no clique keeps ``|a><a|``.
    Agents stop independently; the loop runs over iterations only.

    Args:
        rho_cliques: (A, C, d, d) complex densities, slot ``[i, c]`` the c-th clique of agent i.
        amplitudes: (A, d) complex current amplitudes ``a``.
        mask: (A, C) bool, True where slot ``[i, c]`` holds a clique; ``None`` means all do.
        max_iter: iteration cap (the contract's 24).
        tol: stopping tolerance on ``max D_c`` and on the step.
        weight_floor: lower bound on ``D_c`` in the weights.

    Returns:
        (A, d, d) reconciled densities.
    """
    rc = _check_square("rho_cliques", rho_cliques)
    a = np.asarray(amplitudes, dtype=np.complex128)
    if rc.ndim != 4 or a.shape != (rc.shape[0], rc.shape[-1]):
        raise ValueError(f"rho_cliques must be (A, C, d, d) and amplitudes (A, d); got {rc.shape} and {a.shape}")
    n_agents, n_slots, d, _ = rc.shape
    valid = np.ones((n_agents, n_slots), bool) if mask is None else np.asarray(mask, dtype=bool)
    if valid.shape != (n_agents, n_slots):
        raise ValueError(f"mask must have shape {(n_agents, n_slots)}, got {valid.shape}")
    if max_iter < 0 or tol < 0 or weight_floor <= 0:
        raise ValueError(f"need max_iter >= 0, tol >= 0, weight_floor > 0; got {max_iter}, {tol}, {weight_floor}")
    # Only filled slots are projected and measured: padding slots carry weight 0, and
    # measuring them would only add eigendecompositions.
    projected = np.zeros_like(rc)
    projected[valid] = project_psd_unit_trace(rc[valid])
    rc = projected
    norm2 = np.sum(np.abs(a) ** 2, axis=-1)
    rho = np.einsum("is,it->ist", a, np.conj(a)) / np.where(norm2 > 0, norm2, 1.0)[:, None, None]
    rho[norm2 <= 0] = np.eye(d) / d
    active = np.flatnonzero(valid.any(axis=1))
    for _ in range(max_iter):
        if active.size == 0:
            break
        cur, targets, m_act = rho[active], rc[active], valid[active]
        rows, cols = np.nonzero(m_act)
        dist = np.zeros(m_act.shape)
        dist[rows, cols] = trace_distance(cur[rows], targets[rows, cols])
        moving = ~(dist.max(axis=1) <= tol)
        active, cur, targets, m_act, dist = active[moving], cur[moving], targets[moving], m_act[moving], dist[moving]
        if active.size == 0:
            break
        w = np.where(m_act, 1.0 / np.maximum(dist, weight_floor), 0.0)
        new = project_psd_unit_trace(np.einsum("ic,icst->ist", w, targets) / w.sum(axis=1)[:, None, None])
        rho[active] = new
        active = active[~(trace_distance(new, cur) <= tol)]
    return rho


def reconcile(
    rho_cliques: ArrayLike,
    amplitude: ArrayLike,
    *,
    max_iter: int = 24,
    tol: float = 1e-6,
    weight_floor: float = 1e-6,
) -> CArray:
    """One agent's reconciliation (see :func:`reconcile_batched`).

    Args:
        rho_cliques: (C, d, d) densities of the agent's cliques.
        amplitude: (d,) the agent's current amplitudes.
        max_iter: iteration cap, as in :func:`reconcile_batched`.
        tol: stopping tolerance on ``max D_c`` and on the step.
        weight_floor: lower bound on ``D_c`` in the weights.

    Returns:
        (d, d) reconciled density.
    """
    rc = _check_square("rho_cliques", rho_cliques)
    if rc.ndim != 3:
        raise ValueError(f"rho_cliques must have shape (C, d, d), got {rc.shape}")
    return reconcile_batched(
        rc[None], np.asarray(amplitude)[None], max_iter=max_iter, tol=tol, weight_floor=weight_floor
    )[0]


def amplitudes_from_density(rho: ArrayLike, amplitudes: ArrayLike) -> CArray:
    """New amplitudes ``sqrt(diag rho) · exp(i·arg a)``, batched over leading dims.

    Args:
        rho: (..., d, d) densities.
        amplitudes: (..., d) current amplitudes, whose phases are kept.

    Returns:
        (..., d) complex amplitudes.
    """
    diag = np.real(np.diagonal(_check_square("rho", rho), axis1=-2, axis2=-1))
    return np.sqrt(np.clip(diag, 0.0, None)) * np.exp(1j * np.angle(np.asarray(amplitudes)))


def group_by_agent(agent_ids: ArrayLike, rhos: ArrayLike, n_agents: int) -> tuple[CArray, NDArray[np.bool_]]:
    """Gather per-membership densities into the padded layout of :func:`reconcile_batched`.

    Args:
        agent_ids: (K,) int, the agent of each clique membership.
        rhos: (K, d, d) that membership's one-site density.
        n_agents: number of agents A.

    Returns:
        ``(rho_cliques, mask)``: (A, C, d, d) with C the largest membership count (at least 1),
        zero-padded, and the (A, C) bool mask of filled slots; memberships keep their order.
    """
    ids = np.asarray(agent_ids)
    r = _check_square("rhos", rhos)
    if ids.ndim != 1 or r.ndim != 3 or r.shape[0] != ids.shape[0]:
        raise ValueError(f"agent_ids must be (K,) and rhos (K, d, d); got {ids.shape} and {r.shape}")
    if ids.size and (ids.min() < 0 or ids.max() >= n_agents):
        raise ValueError(f"agent_ids must lie in [0, {n_agents}), got range [{ids.min()}, {ids.max()}]")
    counts = np.bincount(ids, minlength=n_agents)
    order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    slot = np.arange(ids.size) - (np.cumsum(counts) - counts)[sorted_ids]
    out = np.zeros((n_agents, max(int(counts.max(initial=0)), 1), r.shape[-1], r.shape[-1]), np.complex128)
    mask = np.zeros(out.shape[:2], dtype=bool)
    out[sorted_ids, slot] = r[order]
    mask[sorted_ids, slot] = True
    return out, mask
