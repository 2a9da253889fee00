"""Tensor-network kernels for SPIN's clique layer (stages 6 and 7 of the contract).

Every MPS here is open-boundary and is passed as a list of ``m`` cores, one per clique
member, each of shape ``(bond_left, phys_dim, bond_right)`` (index order ``"lpr"``), with
``bond_left = 1`` on the first core and ``bond_right = 1`` on the last. Batched kernels take
``B`` cliques of the same size at once: cores of shape ``(B, bond_left, phys_dim, bond_right)``.

The state a list of cores represents is
``Psi(s_1, ..., s_m) = A_1[0, s_1, :] @ A_2[:, s_2, :] @ ... @ A_m[:, s_m, 0]``.
Density matrices are indexed ``rho[s, s']`` with ``s`` the ket and ``s'`` the bra index:
``rho_k[s, s'] = sum_{others} Psi(.. s ..) conj(Psi(.. s' ..)) / <Psi|Psi>``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [  # the reconciliation kernels live in spin_policies.reconcile
    "amplitudes_from_density",
    "dense_one_site_densities",
    "group_by_agent",
    "interference_cores",
    "interference_cores_batched",
    "mps_one_site_densities",
    "mps_one_site_densities_batched",
    "mps_to_dense",
    "pairwise_coupling_cores",
    "pairwise_coupling_cores_batched",
    "product_cores",
    "product_cores_batched",
    "project_psd_unit_trace",
    "reconcile",
    "reconcile_batched",
    "trace_distance",
]

CArray = NDArray[np.complex128]
FArray = NDArray[np.float64]

# A transfer step whose trace falls below this multiple of its roundoff level has lost the
# state: <Psi|Psi> is zero up to cancellation, and its densities would be noise.
_ZERO_NORM_ULPS = 64.0


def _validate_cores(cores: Sequence[ArrayLike], batched: bool) -> list[CArray]:
    """Convert cores to complex arrays and check their shapes; see the module docstring."""
    if isinstance(cores, np.ndarray) or len(cores) == 0:
        got = f"an ndarray of shape {np.shape(cores)}" if isinstance(cores, np.ndarray) else "0 cores"
        raise ValueError(f"cores must be a non-empty list of arrays, got {got}")
    ndim = 4 if batched else 3
    layout = "(batch, bond_left, phys_dim, bond_right)" if batched else "(bond_left, phys_dim, bond_right)"
    out = [np.asarray(core, dtype=np.complex128) for core in cores]
    for k, core in enumerate(out):
        if core.ndim != ndim or 0 in core.shape:
            raise ValueError(f"cores[{k}] must be a non-empty {ndim}-D array {layout}, got shape {core.shape}")
        if core.shape[:-3] != out[0].shape[:-3]:
            raise ValueError(f"cores[{k}] has batch size {core.shape[0]}, but cores[0] has {out[0].shape[0]}")
        if core.shape[-2] != out[0].shape[-2]:
            raise ValueError(f"cores[{k}] has phys_dim {core.shape[-2]}, but cores[0] has {out[0].shape[-2]}")
        if k + 1 < len(out) and core.shape[-1] != out[k + 1].shape[-3]:
            raise ValueError(
                f"cores[{k}] bond_right = {core.shape[-1]} does not match "
                f"cores[{k + 1}] bond_left = {out[k + 1].shape[-3]}"
            )
    if out[0].shape[-3] != 1:
        raise ValueError(f"cores[0] must have bond_left = 1 (open boundary), got {out[0].shape[-3]}")
    if out[-1].shape[-1] != 1:
        raise ValueError(f"cores[{len(out) - 1}] must have bond_right = 1 (open boundary), got {out[-1].shape[-1]}")
    return out


def _check_finite(cores: list[CArray]) -> None:
    for k, core in enumerate(cores):
        if not np.all(np.isfinite(core)):
            raise ValueError(f"cores[{k}] contains NaN or inf")


def _herm(x: CArray) -> CArray:
    return 0.5 * (x + np.conj(np.swapaxes(x, -1, -2)))


def _densities(cores: list[CArray]) -> tuple[CArray, NDArray[np.bool_]]:
    """Batched one-site densities by environment contraction, O(m·d·χ³) per clique.

    Each core is first scaled to unit Frobenius norm, so no environment can grow (a transfer
    step never raises the trace); the left environments are also rescaled to unit trace, and
    the right ones, which only shrink, are left alone (they could underflow only on chains of
    hundreds of cores). Scales cancel in the normalised densities. A left transfer step whose
    trace falls to roundoff level marks the clique's state as zero-norm. Tiny tensors make numpy's per-call overhead dominant, hence explicit
    ``matmul`` on reshaped views rather than ``einsum``.

    Args:
        cores: validated list of m arrays (B, bond_left, phys_dim, bond_right).

    Returns:
        ``(rho, zero_norm)``: rho (B, m, d, d) and a (B,) mask of cliques whose state vanishes.
    """
    n_batch, phys_dim, m = cores[0].shape[0], cores[0].shape[2], len(cores)
    sizes = [c[0].size for c in cores]
    ends = np.cumsum(sizes).tolist()
    flat = np.concatenate([c.reshape(n_batch, -1) for c in cores], axis=1)
    mag = np.abs(flat)
    starts = [e - n for n, e in zip(sizes, ends, strict=True)]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore", under="ignore"):
        norms = np.sqrt(np.add.reduceat(mag * mag, starts, axis=1))  # (B, m)
        if not np.all((norms > 1e-150) & (norms < 1e150)):
            # Squares may have under- or overflowed: rescale each core by its largest entry.
            peak = np.maximum.reduceat(mag, starts, axis=1)
            mag /= np.repeat(np.where(peak > 0, peak, 1.0), sizes, axis=1)
            norms = np.sqrt(np.add.reduceat(mag * mag, starts, axis=1)) * peak
        zero_norm = ~np.all(norms > 0, axis=1)  # also True for NaN: _finish then names the core
        flat /= np.repeat(np.where(norms > 0, norms, 1.0), sizes, axis=1)
    cores = [flat[:, e - n : e].reshape(c.shape) for c, n, e in zip(cores, sizes, ends, strict=True)]
    conj = [c.conj() for c in cores]
    # Left sweep; env[b, a, a'] has ket index a, bra index a'. half[b, a', s, r] =
    # sum_a env[b, a, a'] core[b, a, s, r] is kept for the densities.
    halves: list[CArray] = [cores[0]]
    traces = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(m - 1):
            _, bl, d, br = cores[k].shape
            half = halves[k].reshape(n_batch, bl * d, br)
            env = np.matmul(half.swapaxes(1, 2), conj[k].reshape(n_batch, bl * d, br))
            trace = env.trace(axis1=1, axis2=2).real
            traces.append(trace)
            env /= trace[:, None, None]
            nxt = cores[k + 1]
            halves.append(np.matmul(env.swapaxes(1, 2), nxt.reshape(n_batch, br, -1)).reshape(nxt.shape))
        # The last step closes the chain: its trace is <Psi|Psi> up to the earlier scales.
        traces.append((halves[-1] * conj[-1]).sum(axis=(1, 2, 3)).real)
        zero_norm |= ~np.all(np.stack(traces, axis=1) > _ZERO_NORM_ULPS * np.finfo(np.float64).eps, axis=1)
        # Right sweep, combined with the stored left halves into the one-site densities.
        rho = np.empty((n_batch, m, phys_dim, phys_dim), dtype=np.complex128)
        env = None
        for k in range(m - 1, -1, -1):
            core = cores[k]
            _, bl, d, br = core.shape
            # right[b, a, s, r'] = sum_r core[b, a, s, r] env_right[b, r, r']
            right = core if env is None else np.matmul(core.reshape(n_batch, bl * d, br), env).reshape(core.shape)
            # The left environment is Hermitian, so sum_a' env_left[a, a'] conj(core[a', s', r'])
            # = conj(half[a, s', r']), and rho[b, s, s'] = sum_{a, r'} right[b, a, s, r'] conj(half[b, a, s', r']).
            rho[:, k] = np.matmul(right, halves[k].conj().swapaxes(-1, -2)).sum(axis=1)
            if k > 0:
                bra_env = conj[k].reshape(n_batch, bl, d * br).swapaxes(1, 2)
                env = np.matmul(right.reshape(n_batch, bl, d * br), bra_env)
        rho = _herm(rho)
        trace = rho.trace(axis1=-2, axis2=-1).real
        rho /= trace[..., None, None]
    zero_norm |= ~np.all(trace > 0, axis=1)
    return rho, zero_norm


def _finish(rho: CArray, zero_norm: NDArray[np.bool_], cores: list[CArray]) -> CArray:
    if zero_norm.any() or not np.isfinite(rho).all():
        _check_finite(cores)
        bad = zero_norm | ~np.isfinite(rho).all(axis=(1, 2, 3))
        where = "" if rho.shape[0] == 1 else f" at batch indices {np.flatnonzero(bad).tolist()}"
        raise ValueError(
            f"cores describe a zero-norm state (<Psi|Psi> = 0 up to roundoff){where}; its densities are undefined"
        )
    return rho


def mps_one_site_densities(cores: Sequence[ArrayLike]) -> CArray:
    """Exact one-site reduced density matrices of an open-boundary MPS.

    Uses left and right environment contractions, O(m·d·χ³); the ``d**m`` joint tensor is
    never formed.

    Args:
        cores: list of m (bond_left, phys_dim, bond_right) complex arrays, index order "lpr",
            with bond_left = 1 on the first core and bond_right = 1 on the last.

    Returns:
        (m, phys_dim, phys_dim) Hermitian PSD unit-trace matrices ``rho[k, s, s']``.

    Raises:
        ValueError: on bad shapes or bonds, or if the state has zero norm.
    """
    checked = [c[None] for c in _validate_cores(cores, batched=False)]
    return _finish(*_densities(checked), checked)[0]


def mps_one_site_densities_batched(cores: Sequence[ArrayLike]) -> CArray:
    """One-site densities of B same-size cliques at once (see :func:`mps_one_site_densities`).

    Args:
        cores: list of m (B, bond_left, phys_dim, bond_right) complex arrays, index order "blpr".

    Returns:
        (B, m, phys_dim, phys_dim) densities ``rho[b, k, s, s']``.

    Raises:
        ValueError: on bad shapes or bonds, or naming the cliques whose state has zero norm.
    """
    checked = _validate_cores(cores, batched=True)
    return _finish(*_densities(checked), checked)


def mps_to_dense(cores: Sequence[ArrayLike]) -> CArray:
    """Contract an MPS into its full joint tensor (reference only: memory ``d**m``).

    Args:
        cores: list of m (bond_left, phys_dim, bond_right) complex arrays, index order "lpr".

    Returns:
        The amplitude tensor ``Psi`` of shape ``(phys_dim,) * m``, indexed ``Psi[s_1, ..., s_m]``.
    """
    checked = _validate_cores(cores, batched=False)
    _check_finite(checked)
    psi = checked[0][0]  # (d, bond_right)
    for core in checked[1:]:
        psi = np.tensordot(psi, core, axes=([-1], [0]))
    return psi[..., 0]


def dense_one_site_densities(cores: Sequence[ArrayLike]) -> CArray:
    """Reference one-site densities by explicit enumeration of the ``d**m`` joint tensor.

    Args:
        cores: list of m (bond_left, phys_dim, bond_right) complex arrays, index order "lpr".

    Returns:
        (m, phys_dim, phys_dim) densities ``rho[k, s, s']``, as :func:`mps_one_site_densities`.

    Raises:
        ValueError: if the state has zero norm.
    """
    psi = mps_to_dense(cores)
    norm = float(np.vdot(psi, psi).real)
    if not norm > 0:
        raise ValueError("cores describe a zero-norm state; its densities are undefined")
    phys_dim = psi.shape[0]
    out = np.empty((psi.ndim, phys_dim, phys_dim), dtype=np.complex128)
    for k in range(psi.ndim):
        member_first = np.moveaxis(psi, k, 0).reshape(phys_dim, -1)
        out[k] = member_first @ member_first.conj().T / norm
    return out


# --------------------------------------------------------------------------- clique states


def _as_batch_vectors(name: str, value: ArrayLike, batched: bool) -> CArray:
    arr = np.asarray(value, dtype=np.complex128)
    want = 3 if batched else 2
    layout = "(B, m, phys_dim)" if batched else "(m, phys_dim)"
    if arr.ndim != want or 0 in arr.shape:
        raise ValueError(f"{name} must be a non-empty {want}-D array {layout}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr if batched else arr[None]


def _two_branch_cores(psi: CArray, phi: CArray, beta: CArray) -> list[CArray]:
    """Cores of ``⊗psi_k + beta·⊗phi_k`` for psi, phi (B, m, d) and beta (B,); χ = 2."""
    m = psi.shape[1]
    if m == 1:
        return [(psi[:, 0] + beta[:, None] * phi[:, 0])[:, None, :, None]]
    first = np.stack([psi[:, 0], beta[:, None] * phi[:, 0]], axis=-1)[:, None]
    branches = np.stack([psi, phi], axis=2)  # (B, m, 2, d): both branches of every member at once
    middle = branches[:, 1:-1, :, :, None] * np.eye(2)[:, None, :]  # (B, m - 2, 2, d, 2), diag(psi_k, phi_k)
    return [first, *middle.swapaxes(0, 1), branches[:, -1, :, :, None]]


def product_cores_batched(amplitudes: ArrayLike) -> list[CArray]:
    """The prototype's clique MPS for B cliques: a product state written with χ = 2.

    First core ``[p_1, p_1]`` (1×d×2), middle ``diag(p_k, p_k)`` (2×d×2), last ``[p_m; p_m]``
    (2×d×1): both bond channels carry the same vector, so ``Psi = 2·⊗p_k`` and every one-site
    density is ``|p_k><p_k| / ||p_k||²``. A single member gives the core ``p`` (1×d×1).

    Args:
        amplitudes: (B, m, phys_dim) complex member amplitudes ``p[b, k, s]``.

    Returns:
        list of m (B, bond_left, phys_dim, bond_right) cores.
    """
    p = _as_batch_vectors("amplitudes", amplitudes, batched=True)
    if p.shape[1] == 1:
        return [p[:, 0][:, None, :, None]]
    return _two_branch_cores(p, p, np.ones(p.shape[0], dtype=np.complex128))


def product_cores(amplitudes: ArrayLike) -> list[CArray]:
    """Unbatched :func:`product_cores_batched`: amplitudes (m, phys_dim) -> m "lpr" cores."""
    return [c[0] for c in product_cores_batched(_as_batch_vectors("amplitudes", amplitudes, batched=False))]


def interference_cores_batched(psi: ArrayLike, phi: ArrayLike, beta: complex | ArrayLike) -> list[CArray]:
    """Cores of the entangled clique state ``|Psi> = ⊗psi_k + beta·⊗phi_k`` (χ = 2).

    First core ``[psi_1, beta·phi_1]``, middle ``diag(psi_k, phi_k)``, last ``[psi_m; phi_m]``.
    With ``phi_k = psi_k·exp(i·theta_k)`` the density of member k depends on the others through
    ``Omega_j = sum_s |psi_j(s)|² exp(i·theta_j(s))``. A single member gives ``psi + beta·phi``.

    Args:
        psi: (B, m, phys_dim) complex first-branch amplitudes.
        phi: (B, m, phys_dim) complex second-branch amplitudes.
        beta: complex branch weight, a scalar or one per clique (B,).

    Returns:
        list of m (B, bond_left, phys_dim, bond_right) cores.
    """
    psi_arr = _as_batch_vectors("psi", psi, batched=True)
    phi_arr = _as_batch_vectors("phi", phi, batched=True)
    if phi_arr.shape != psi_arr.shape:
        raise ValueError(f"phi must have the shape of psi {psi_arr.shape}, got {phi_arr.shape}")
    beta_arr = np.asarray(beta, dtype=np.complex128)
    if beta_arr.ndim == 0:
        beta_arr = np.full(psi_arr.shape[0], beta_arr)
    if beta_arr.shape != (psi_arr.shape[0],) or not np.all(np.isfinite(beta_arr)):
        raise ValueError(
            f"beta must be a finite scalar or an array of shape ({psi_arr.shape[0]},), got {np.shape(beta)}"
        )
    return _two_branch_cores(psi_arr, phi_arr, beta_arr)


def interference_cores(psi: ArrayLike, phi: ArrayLike, beta: complex) -> list[CArray]:
    """Unbatched :func:`interference_cores_batched`: psi, phi (m, phys_dim) -> m "lpr" cores."""
    psi_arr = _as_batch_vectors("psi", psi, batched=False)
    phi_arr = _as_batch_vectors("phi", phi, batched=False)
    if np.ndim(beta) != 0:
        raise ValueError(f"beta must be a complex scalar, got shape {np.shape(beta)}")
    return [c[0] for c in interference_cores_batched(psi_arr, phi_arr, beta)]


def pairwise_coupling_cores_batched(
    amplitudes: ArrayLike, coupling: ArrayLike, *, rtol: float = 1e-12, max_bond: int | None = None
) -> list[CArray]:
    """Cores of a clique state with pairwise coupling between consecutive members.

    The state is ``Psi(s) = prod_k psi_k(s_k) · prod_{k=1}^{m-1} W_k(s_k, s_{k+1})``, members
    in the clique's order, with complex d×d coupling matrices ``W_k`` (e.g. a phase coupling
    ``W(s, s') = exp(i·J·f(s)·f(s'))``; an all-ones ``W`` gives a product state). Each
    ``W_k = U_k S_k V_k^H`` is factorised by SVD, so the bond between members k and k+1 has
    dimension ``rank W_k`` (singular values ``<= rtol·max`` dropped) and the MPS is exact. In a
    batch each bond takes the largest rank over the batch, padding with zero channels.

    Args:
        amplitudes: (B, m, phys_dim) complex member amplitudes ``psi[b, k, s]``.
        coupling: one (d, d) matrix for every bond, (m - 1, d, d) one per bond, or
            (B, m - 1, d, d); indexed ``W[..., s_k, s_{k+1}]``.
        rtol: relative singular-value cut that defines the numerical rank, in [0, 1).
        max_bond: optional cap on the bond dimension; when it cuts a rank the state is the
            bond-wise SVD truncation, no longer exact. ``None`` keeps every rank.

    Returns:
        list of m (B, bond_left, phys_dim, bond_right) cores, bond k of size ``rank W_k``.
    """
    psi = _as_batch_vectors("amplitudes", amplitudes, batched=True)
    n_batch, m, d = psi.shape
    if not 0.0 <= rtol < 1.0:
        raise ValueError(f"rtol must be in [0, 1), got {rtol}")
    if max_bond is not None and (not isinstance(max_bond, (int, np.integer)) or max_bond < 1):
        raise ValueError(f"max_bond must be a positive int or None, got {max_bond!r}")
    w = np.asarray(coupling, dtype=np.complex128)
    allowed = [(d, d), (m - 1, d, d), (n_batch, m - 1, d, d)]
    if w.shape not in allowed or not np.all(np.isfinite(w)):
        raise ValueError(f"coupling must be finite with one of the shapes {allowed}, got {w.shape}")
    if m == 1:
        return [psi[:, 0][:, None, :, None]]
    w = np.broadcast_to(w, (n_batch, m - 1, d, d))
    u, sv, vh = np.linalg.svd(w)  # u (B, m-1, d, d), sv (B, m-1, d), vh (B, m-1, d, d)
    sv = np.where(sv > rtol * sv[..., :1], sv, 0.0)
    left_f = u * np.sqrt(sv)[..., None, :]  # left_f[b, k, s, r]
    right_f = np.swapaxes(vh, -1, -2) * np.sqrt(sv)[..., None, :]  # right_f[b, k, s', r]
    ranks = np.maximum(np.count_nonzero(sv, axis=-1).max(axis=0), 1)
    if max_bond is not None:
        ranks = np.minimum(ranks, max_bond)
    cores = []
    for k in range(m):
        core = psi[:, k][:, None, :, None]  # (B, 1, d, 1)
        if k > 0:
            core = core * np.swapaxes(right_f[:, k - 1, :, : ranks[k - 1]], 1, 2)[:, :, :, None]
        if k < m - 1:
            core = core * left_f[:, k, :, : ranks[k]][:, None, :, :]
        cores.append(core)
    return cores


def pairwise_coupling_cores(
    amplitudes: ArrayLike, coupling: ArrayLike, *, rtol: float = 1e-12, max_bond: int | None = None
) -> list[CArray]:
    """Unbatched :func:`pairwise_coupling_cores_batched`: amplitudes (m, phys_dim), coupling
    (d, d) or (m - 1, d, d) -> m "lpr" cores."""
    psi = _as_batch_vectors("amplitudes", amplitudes, batched=False)
    w = np.asarray(coupling)
    if w.ndim not in (2, 3):
        raise ValueError(f"coupling must have shape (d, d) or (m - 1, d, d), got {w.shape}")
    return [c[0] for c in pairwise_coupling_cores_batched(psi, w, rtol=rtol, max_bond=max_bond)]


# Stage 7 kernels, kept importable from here: SPIN reads the whole clique layer as one module.
from spin_policies.reconcile import (  # noqa: E402
    amplitudes_from_density,
    group_by_agent,
    project_psd_unit_trace,
    reconcile,
    reconcile_batched,
    trace_distance,
)
