"""Tensor kernels against dense enumeration and closed forms; reconciliation properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spin_policies import tensor as tn

PHYS_DIM = 5


def random_cores(rng, m, bonds, batch=None, d=PHYS_DIM):
    """m random complex cores with interior bond dims `bonds` (length m - 1)."""
    dims = [1, *bonds, 1]
    lead = () if batch is None else (batch,)
    return [
        rng.normal(size=lead + (dims[k], d, dims[k + 1])) + 1j * rng.normal(size=lead + (dims[k], d, dims[k + 1]))
        for k in range(m)
    ]


def random_amplitudes(rng, *shape):
    a = rng.normal(size=shape) + 1j * rng.normal(size=shape)
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def random_density(rng, d=PHYS_DIM, rank=None):
    x = rng.normal(size=(d, rank or d)) + 1j * rng.normal(size=(d, rank or d))
    rho = x @ x.conj().T
    return rho / np.trace(rho).real


# --------------------------------------------------------------------------- MPS kernels


@pytest.mark.parametrize("m", range(1, 9))
def test_mps_matches_dense_enumeration(m):
    rng = np.random.default_rng(100 + m)
    cores = random_cores(rng, m, rng.integers(1, 9, size=m - 1))
    np.testing.assert_allclose(tn.mps_one_site_densities(cores), tn.dense_one_site_densities(cores), rtol=0, atol=1e-12)


def test_mps_matches_dense_at_full_bond():
    cores = random_cores(np.random.default_rng(7), 8, [8] * 7)
    np.testing.assert_allclose(tn.mps_one_site_densities(cores), tn.dense_one_site_densities(cores), rtol=0, atol=1e-12)


@pytest.mark.parametrize("m", [1, 2, 3, 6])
def test_batched_equals_unbatched(m):
    rng = np.random.default_rng(m)
    cores = random_cores(rng, m, rng.integers(1, 6, size=m - 1), batch=4)
    batched = tn.mps_one_site_densities_batched(cores)
    assert batched.shape == (4, m, PHYS_DIM, PHYS_DIM)
    for b in range(4):
        np.testing.assert_allclose(batched[b], tn.mps_one_site_densities([c[b] for c in cores]), rtol=0, atol=1e-13)


@pytest.mark.parametrize("m", [1, 4, 7])
def test_densities_are_density_matrices(m):
    rng = np.random.default_rng(3 * m)
    rho = tn.mps_one_site_densities(random_cores(rng, m, rng.integers(1, 9, size=m - 1)))
    assert rho.shape == (m, PHYS_DIM, PHYS_DIM)
    np.testing.assert_allclose(rho, np.conj(np.swapaxes(rho, -1, -2)), atol=1e-15)
    np.testing.assert_allclose(np.trace(rho, axis1=1, axis2=2), 1.0, atol=1e-13)
    assert np.linalg.eigvalsh(rho).min() > -1e-13


def test_densities_ignore_core_scale():
    rng = np.random.default_rng(11)
    cores = random_cores(rng, 5, [3, 4, 2, 3])
    scaled = [c * f for c, f in zip(cores, [1e-200, 3.0, 1e200, 0.5j, 7.0], strict=True)]
    np.testing.assert_allclose(tn.mps_one_site_densities(scaled), tn.mps_one_site_densities(cores), atol=1e-12)


def test_mps_to_dense_matches_explicit_product():
    rng = np.random.default_rng(5)
    cores = random_cores(rng, 3, [2, 3], d=3)
    psi = tn.mps_to_dense(cores)
    for s in np.ndindex(3, 3, 3):
        expected = (cores[0][:, s[0], :] @ cores[1][:, s[1], :] @ cores[2][:, s[2], :])[0, 0]
        assert psi[s] == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("cores", "match"),
    [
        ([], "non-empty list"),
        ([np.ones((1, 5))], "3-D array"),
        ([np.ones((2, 5, 1))], "bond_left = 1"),
        ([np.ones((1, 5, 2)), np.ones((2, 5, 2))], "bond_right = 1"),
        ([np.ones((1, 5, 2)), np.ones((3, 5, 1))], "does not match"),
        ([np.ones((1, 5, 2)), np.ones((2, 4, 1))], "phys_dim"),
        ([np.full((1, 5, 1), np.nan)], "NaN or inf"),
        ([np.ones((1, 5, 2)), np.full((2, 5, 1), np.inf)], "cores\\[1\\] contains NaN or inf"),
    ],
)
def test_bad_cores_raise(cores, match):
    with pytest.raises(ValueError, match=match):
        tn.mps_one_site_densities(cores)


def test_zero_norm_raises():
    psi = random_amplitudes(np.random.default_rng(0), 4, PHYS_DIM)
    with pytest.raises(ValueError, match="zero-norm"):
        tn.mps_one_site_densities(tn.product_cores(np.zeros((3, PHYS_DIM))))
    with pytest.raises(ValueError, match="zero-norm"):  # exact cancellation of the two branches
        tn.mps_one_site_densities(tn.interference_cores(psi, psi, -1.0))
    batch = np.stack([psi, np.zeros_like(psi), psi])
    with pytest.raises(ValueError, match=r"batch indices \[1\]"):
        tn.mps_one_site_densities_batched(tn.product_cores_batched(batch))


# --------------------------------------------------------------------------- clique states


@pytest.mark.parametrize("m", [1, 2, 3, 9])
def test_product_cores_are_the_prototypes_no_op(m):
    a = random_amplitudes(np.random.default_rng(m), m, PHYS_DIM)
    cores = tn.product_cores(a)
    middle = [(2, PHYS_DIM, 2)] * (m - 2)
    expected_shapes = [(1, PHYS_DIM, 1)] if m == 1 else [(1, PHYS_DIM, 2), *middle, (2, PHYS_DIM, 1)]
    assert [c.shape for c in cores] == expected_shapes
    rho = tn.mps_one_site_densities(cores)
    np.testing.assert_allclose(rho, np.einsum("ks,kt->kst", a, a.conj()), atol=1e-12)
    np.testing.assert_allclose(np.real(np.diagonal(rho, axis1=1, axis2=2)), np.abs(a) ** 2, atol=1e-12)
    # Stage 7 then changes nothing either: the amplitudes come back to 1e-12.
    for k in range(m):
        rho_k = tn.reconcile(rho[k : k + 1], a[k])
        np.testing.assert_allclose(tn.amplitudes_from_density(rho_k, a[k]), a[k], atol=1e-12)


def test_product_cores_batched_equals_unbatched():
    a = random_amplitudes(np.random.default_rng(2), 3, 4, PHYS_DIM)
    batched = tn.product_cores_batched(a)
    for b in range(3):
        for got, want in zip(batched, tn.product_cores(a[b]), strict=True):
            np.testing.assert_array_equal(got[b], want)


def interference_closed_form(psi, theta, beta):
    """rho_k of ⊗psi + beta ⊗(psi e^{i theta}) from the members' norms n_j and Omega_j."""
    phi = psi * np.exp(1j * theta)
    norms = np.sum(np.abs(psi) ** 2, axis=1)
    omega = np.sum(np.abs(psi) ** 2 * np.exp(1j * theta), axis=1)
    out = []
    for k in range(psi.shape[0]):
        others = np.arange(psi.shape[0]) != k
        n_rest, w_rest = np.prod(norms[others]), np.prod(omega[others])
        rho = n_rest * (np.outer(psi[k], psi[k].conj()) + abs(beta) ** 2 * np.outer(phi[k], phi[k].conj()))
        rho = rho + np.conj(beta * w_rest) * np.outer(psi[k], phi[k].conj())
        rho = rho + beta * w_rest * np.outer(phi[k], psi[k].conj())
        out.append(rho / np.trace(rho).real)
    return np.array(out)


@pytest.mark.parametrize("m", [1, 2, 3, 6])
def test_interference_matches_dense_and_omega_closed_form(m):
    rng = np.random.default_rng(20 + m)
    psi = random_amplitudes(rng, m, PHYS_DIM)
    theta = rng.uniform(0, 2 * np.pi, size=(m, PHYS_DIM))
    beta = 0.7 * np.exp(0.3j)
    cores = tn.interference_cores(psi, psi * np.exp(1j * theta), beta)
    if m > 1:
        assert max(c.shape[2] for c in cores) == 2
    rho = tn.mps_one_site_densities(cores)
    np.testing.assert_allclose(rho, tn.dense_one_site_densities(cores), atol=1e-12)
    np.testing.assert_allclose(rho, interference_closed_form(psi, theta, beta), atol=1e-12)


def test_interference_with_constant_phases_is_a_product_state():
    rng = np.random.default_rng(1)
    psi = random_amplitudes(rng, 5, PHYS_DIM)
    theta = np.repeat(rng.uniform(0, 2 * np.pi, size=(5, 1)), PHYS_DIM, axis=1)  # independent of s
    rho = tn.mps_one_site_densities(tn.interference_cores(psi, psi * np.exp(1j * theta), 0.9))
    np.testing.assert_allclose(rho, np.einsum("ks,kt->kst", psi, psi.conj()), atol=1e-12)


def test_interference_marginal_depends_on_the_other_members():
    rng = np.random.default_rng(2)
    psi = random_amplitudes(rng, 4, PHYS_DIM)
    theta = np.zeros((4, PHYS_DIM))
    theta[:, 4] = np.pi / 4  # the Tracking pattern: a phase on "pin" only
    rho = tn.mps_one_site_densities(tn.interference_cores(psi, psi * np.exp(1j * theta), 1.0))
    assert np.abs(rho[0] - np.outer(psi[0], psi[0].conj())).max() > 1e-3
    # Changing only member 3's phases moves member 0's marginal, as Omega_3 predicts.
    theta2 = theta.copy()
    theta2[3] = np.linspace(0, np.pi, PHYS_DIM)
    rho2 = tn.mps_one_site_densities(tn.interference_cores(psi, psi * np.exp(1j * theta2), 1.0))
    assert np.abs(rho2[0] - rho[0]).max() > 1e-3
    np.testing.assert_allclose(rho2, interference_closed_form(psi, theta2, 1.0), atol=1e-12)


def test_interference_batched_equals_unbatched():
    rng = np.random.default_rng(3)
    psi, phi = random_amplitudes(rng, 3, 4, PHYS_DIM), random_amplitudes(rng, 3, 4, PHYS_DIM)
    beta = np.array([0.5, -1j, 2.0])
    rho = tn.mps_one_site_densities_batched(tn.interference_cores_batched(psi, phi, beta))
    for b in range(3):
        want = tn.mps_one_site_densities(tn.interference_cores(psi[b], phi[b], beta[b]))
        np.testing.assert_allclose(rho[b], want, atol=1e-13)


def pairwise_dense(psi, w):
    """Psi(s) = prod_k psi_k(s_k) prod_k W_k(s_k, s_k+1) by broadcasting over all d^m states."""
    m, d = psi.shape
    out = np.ones((d,) * m, dtype=complex)
    for k in range(m):
        out = out * psi[k].reshape((1,) * k + (d,) + (1,) * (m - k - 1))
    for k in range(m - 1):
        out = out * w[k].reshape((1,) * k + (d, d) + (1,) * (m - k - 2))
    return out


@pytest.mark.parametrize(("m", "rank"), [(1, 2), (2, 1), (3, 2), (5, 3), (4, 5)])
def test_pairwise_coupling_is_exact_with_bond_rank(m, rank):
    rng = np.random.default_rng(10 * m + rank)
    psi = random_amplitudes(rng, m, PHYS_DIM)
    x = rng.normal(size=(m - 1, PHYS_DIM, rank)) + 1j * rng.normal(size=(m - 1, PHYS_DIM, rank))
    y = rng.normal(size=(m - 1, rank, PHYS_DIM)) + 1j * rng.normal(size=(m - 1, rank, PHYS_DIM))
    w = x @ y  # (m - 1, d, d), each of rank `rank`
    cores = tn.pairwise_coupling_cores(psi, w)
    assert [c.shape[2] for c in cores[:-1]] == [rank] * (m - 1)
    np.testing.assert_allclose(tn.mps_to_dense(cores), pairwise_dense(psi, w), rtol=1e-10, atol=1e-14)
    rho = tn.mps_one_site_densities(cores)
    np.testing.assert_allclose(rho, tn.dense_one_site_densities(cores), atol=1e-12)


def test_pairwise_phase_coupling_and_product_limit():
    rng = np.random.default_rng(4)
    psi = random_amplitudes(rng, 4, PHYS_DIM)
    f = np.array([1.0, -1.0, 0.0, 0.0, 0.5])
    w = np.exp(1j * 0.8 * np.outer(f, f))  # one shared phase coupling for every bond
    cores = tn.pairwise_coupling_cores(psi, w)
    assert cores[0].shape[2] == np.linalg.matrix_rank(w)
    np.testing.assert_allclose(tn.mps_to_dense(cores), pairwise_dense(psi, [w] * 3), atol=1e-12)
    product = tn.mps_one_site_densities(tn.pairwise_coupling_cores(psi, np.ones((PHYS_DIM, PHYS_DIM))))
    assert [c.shape[2] for c in tn.pairwise_coupling_cores(psi, np.ones((PHYS_DIM, PHYS_DIM)))] == [1, 1, 1, 1]
    np.testing.assert_allclose(product, np.einsum("ks,kt->kst", psi, psi.conj()), atol=1e-12)
    truncated = tn.pairwise_coupling_cores(psi, w, max_bond=2)
    assert max(c.shape[2] for c in truncated) == 2
    batched = tn.pairwise_coupling_cores_batched(np.stack([psi, psi]), w)
    for got, want in zip(batched, cores, strict=True):
        np.testing.assert_allclose(got[1], want, atol=1e-14)
    with pytest.raises(ValueError, match="coupling must"):
        tn.pairwise_coupling_cores(psi, np.ones((2, PHYS_DIM, PHYS_DIM)))


# --------------------------------------------------------------------------- reconciliation


def test_projection_properties():
    rng = np.random.default_rng(0)
    rho = random_density(rng)
    np.testing.assert_allclose(tn.project_psd_unit_trace(rho), rho, atol=1e-14)
    evecs = np.linalg.qr(rng.normal(size=(PHYS_DIM, PHYS_DIM)) + 1j * rng.normal(size=(PHYS_DIM, PHYS_DIM)))[0]
    h = evecs @ np.diag([2.0, 1.0, 0.5, -0.3, -1.0]) @ evecs.conj().T
    p = tn.project_psd_unit_trace(h)
    np.testing.assert_allclose(np.linalg.eigvalsh(p), [0.0, 0.0, 0.5 / 3.5, 1 / 3.5, 2 / 3.5], atol=1e-13)
    mixed = np.broadcast_to(np.eye(3) / 3, (2, 3, 3))
    np.testing.assert_allclose(tn.project_psd_unit_trace(np.zeros((2, 3, 3))), mixed)  # no positive eigenvalue


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6))
def test_projection_gives_density_matrices_and_is_idempotent(seed, d):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(3, d, d)) + 1j * rng.normal(size=(3, d, d))
    p = tn.project_psd_unit_trace(x)
    np.testing.assert_allclose(p, np.conj(np.swapaxes(p, -1, -2)), atol=1e-14)
    np.testing.assert_allclose(np.trace(p, axis1=1, axis2=2), 1.0, atol=1e-12)
    assert np.linalg.eigvalsh(p).min() > -1e-12
    np.testing.assert_allclose(tn.project_psd_unit_trace(p), p, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_trace_distance_is_a_bounded_metric(seed):
    rng = np.random.default_rng(seed)
    a, b, c = (random_density(rng, rank=int(rng.integers(1, PHYS_DIM + 1))) for _ in range(3))
    dab = float(tn.trace_distance(a, b))
    assert 0.0 <= dab <= 1.0 + 1e-12
    assert dab == pytest.approx(float(tn.trace_distance(b, a)), abs=1e-14)
    assert float(tn.trace_distance(a, a)) < 1e-14
    assert dab <= float(tn.trace_distance(a, c)) + float(tn.trace_distance(c, b)) + 1e-12


def test_trace_distance_of_pure_states():
    rng = np.random.default_rng(1)
    u, v = random_amplitudes(rng, 2, PHYS_DIM)
    expected = np.sqrt(1 - abs(np.vdot(u, v)) ** 2)
    got = tn.trace_distance(np.outer(u, u.conj())[None], np.outer(v, v.conj())[None])
    np.testing.assert_allclose(got, [expected], atol=1e-12)


def test_reconcile_fixed_points():
    rng = np.random.default_rng(2)
    a = random_amplitudes(rng, PHYS_DIM)
    rho = random_density(rng)
    np.testing.assert_allclose(tn.reconcile(rho[None], a), rho, atol=1e-12)  # a single clique
    np.testing.assert_allclose(tn.reconcile(np.stack([rho] * 4), a), rho, atol=1e-12)  # identical cliques
    pure = np.outer(a, a.conj())
    np.testing.assert_allclose(tn.reconcile(np.stack([pure] * 3), a), pure, atol=1e-14)


def test_reconcile_majority_is_the_median():
    rng = np.random.default_rng(3)
    a = random_amplitudes(rng, PHYS_DIM)
    major, outlier = random_density(rng), random_density(rng, rank=1)
    out = tn.reconcile(np.stack([major, outlier, major, major]), a)
    assert float(tn.trace_distance(out, major)) < 1e-4
    eig = np.linalg.eigvalsh(out)
    assert eig.min() > -1e-12 and np.trace(out).real == pytest.approx(1.0, abs=1e-12)


def test_reconcile_batched_equals_per_agent_loop():
    rng = np.random.default_rng(4)
    n_agents = 6
    member_of = np.array([0, 1, 1, 2, 2, 2, 4, 5, 5, 1])  # agent 3 has no clique
    rhos = np.stack([random_density(rng) for _ in member_of])
    amps = random_amplitudes(rng, n_agents, PHYS_DIM)
    padded, mask = tn.group_by_agent(member_of, rhos, n_agents)
    assert padded.shape == (n_agents, 3, PHYS_DIM, PHYS_DIM)
    np.testing.assert_array_equal(mask.sum(axis=1), [1, 3, 3, 0, 1, 2])
    np.testing.assert_array_equal(padded[1, :3], rhos[[1, 2, 9]])
    out = tn.reconcile_batched(padded, amps, mask)
    for i in range(n_agents):
        own = rhos[member_of == i]
        want = np.outer(amps[i], amps[i].conj()) if own.size == 0 else tn.reconcile(own, amps[i])
        np.testing.assert_allclose(out[i], want, atol=1e-13)


def test_amplitudes_from_density_keeps_phases():
    rng = np.random.default_rng(5)
    a = random_amplitudes(rng, 3, PHYS_DIM)
    rho = np.stack([random_density(rng) for _ in range(3)])
    new = tn.amplitudes_from_density(rho, a)
    np.testing.assert_allclose(np.abs(new) ** 2, np.real(np.diagonal(rho, axis1=1, axis2=2)), atol=1e-14)
    np.testing.assert_allclose(np.angle(new), np.angle(a), atol=1e-12)


def test_reconcile_rejects_bad_shapes():
    with pytest.raises(ValueError, match="rho_cliques"):
        tn.reconcile_batched(np.zeros((2, 3, 5, 5)), np.zeros((3, 5)))
    with pytest.raises(ValueError, match="mask"):
        tn.reconcile_batched(np.zeros((2, 3, 5, 5)), np.zeros((2, 5)), np.ones((2, 2), bool))
    with pytest.raises(ValueError, match="agent_ids"):
        tn.group_by_agent(np.array([0, 7]), np.zeros((2, 5, 5)), 3)
