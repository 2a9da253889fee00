"""SPIN's compiled per-step kernels against the numpy form of their formulas, on random rows.

The references are the array expressions the kernels replaced, written out once here.
Random inputs include the edge cases the formulas treat apart: zero signals (no
direction), vanishing amplitudes (the uniform reset), zero cardinal mass, and values at
the clipping bounds.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spin_policies import spin_kernels
from spin_policies.base import direction_weights
from spin_policies.mapper import load_mapper
from spin_policies.targets import consensus, nearest_goal_ranks, ring_slots_multigoal

EXACT = 1e-12


def ref_reweight(a: np.ndarray, nu: np.ndarray, gamma: float, dt: float) -> np.ndarray:
    mu = np.abs(a) ** 2
    out = a * np.exp((np.minimum(np.sqrt(nu / np.maximum(mu, 1e-8)), gamma) - 1.0) * dt)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    dead = norm[:, 0] < 1e-8
    out = out / np.where(norm < 1e-8, 1.0, norm)
    out[dead] = 1.0 / np.sqrt(5.0)
    return out


def ref_coverage_modulation(nu: np.ndarray, s: np.ndarray) -> np.ndarray:
    card = nu[:, :4] / np.maximum(nu[:, :4].sum(axis=1, keepdims=True), 1e-12)
    cardinal = 0.25 * card + 0.75 * direction_weights(s)
    pin = np.clip(0.07 + 0.10 * np.exp(-np.linalg.norm(s, axis=1) / 10.0), 0.07, 0.17)[:, None]
    return np.concatenate([(1.0 - pin) * cardinal, pin], axis=1)


def ref_post_modulation(p: np.ndarray, coherence: np.ndarray, degree: np.ndarray, s: np.ndarray) -> np.ndarray:
    coh = coherence / 20.0
    crowd = 1.0 - np.exp(-degree / 2.0)
    blend = np.clip(0.24 + 0.34 * coh + 0.22 * crowd, 0.24, 0.82)[:, None]
    card = p[:, :4] / np.maximum(p[:, :4].sum(axis=1, keepdims=True), 1e-12)
    cardinal = (1.0 - blend) * card + blend * direction_weights(s)
    pin = p[:, 4] * (1.0 - np.clip(0.08 + 0.24 * coh + 0.22 * crowd, 0.0, 0.65))
    return np.concatenate([(1.0 - pin[:, None]) * cardinal, pin[:, None]], axis=1)


def ref_action(p: np.ndarray, s: np.ndarray, mix: float) -> np.ndarray:
    p = np.maximum(p, 1e-6)
    p = p / p.sum(axis=1, keepdims=True)
    norm = np.linalg.norm(s, axis=1)
    d = np.where(norm[:, None] > 1e-8, s / np.where(norm > 1e-8, norm, 1.0)[:, None], 0.0)
    mx = mix * (p[:, 2] - p[:, 3]) + (1.0 - mix) * d[:, 0]
    my = mix * (p[:, 0] - p[:, 1]) + (1.0 - mix) * d[:, 1]
    conf = np.clip(0.25 + 0.55 * p[:, :4].max(axis=1) + 0.20 * np.minimum(norm / 40.0, 1.0), 0.2, 0.95)
    mx, my = np.tanh(mx) * conf, np.tanh(my) * conf
    action = np.stack([p[:, 4], np.maximum(-mx, 0), np.maximum(mx, 0), np.maximum(-my, 0), np.maximum(my, 0)], 1)
    return np.clip(action, 0.0, 1.0)


def signals(rng: np.random.Generator, n: int) -> np.ndarray:
    s = rng.normal(0.0, 30.0, size=(n, 2))
    s[rng.random(n) < 0.15] = 0.0  # no direction
    s[rng.random(n) < 0.15, 0] = 0.0  # on an axis
    s[rng.random(n) < 0.1] *= 1e-9  # shorter than the 1e-8 cut
    return s


def distributions(rng: np.random.Generator, n: int) -> np.ndarray:
    p = rng.dirichlet(np.full(5, 0.5), size=n)
    p[rng.random(n) < 0.1, :4] = 0.0  # no cardinal mass
    p[rng.random((n, 5)) < 0.1] = 0.0
    return p


CASES = {"seed": st.integers(0, 2**32 - 1), "n": st.integers(1, 60)}


@settings(max_examples=60, deadline=None)
@given(**CASES, gamma=st.floats(1.0, 10.0), dt=st.floats(0.01, 1.0))
def test_reweight(seed: int, n: int, gamma: float, dt: float) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, 5)) + 1j * rng.normal(size=(n, 5))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    a[rng.random(n) < 0.1] = 1e-12  # vanishing rows: the uniform reset
    nu = distributions(rng, n)
    np.testing.assert_allclose(spin_kernels.reweight(a, nu, gamma, dt), ref_reweight(a, nu, gamma, dt), atol=EXACT)


@settings(max_examples=60, deadline=None)
@given(**CASES)
def test_coverage_modulation(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    nu, s = distributions(rng, n), signals(rng, n)
    np.testing.assert_allclose(spin_kernels.coverage_modulation(nu, s), ref_coverage_modulation(nu, s), atol=EXACT)


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(**CASES)
def test_coverage_post_modulation(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    p, s = distributions(rng, n), signals(rng, n)
    coherence = rng.uniform(0.0, 4.0, size=n) * (rng.random(n) < 0.8)  # 4 = the maximum for d = 5
    degree = rng.integers(0, 9, size=n).astype(np.intp)
    got = spin_kernels.coverage_post_modulation(p, coherence, degree, s)
    np.testing.assert_allclose(got, ref_post_modulation(p, coherence, degree, s), atol=EXACT)


@settings(max_examples=60, deadline=None)
@given(**CASES, mix=st.floats(0.0, 1.0))
def test_action_map(seed: int, n: int, mix: float) -> None:
    rng = np.random.default_rng(seed)
    p, s = distributions(rng, n), signals(rng, n)
    got = spin_kernels.action_map(p, s, mix)
    np.testing.assert_allclose(got, ref_action(p, s, mix), atol=EXACT)
    assert got.min() >= 0.0 and got.max() <= 1.0


def test_kernels_take_strided_rows() -> None:
    """SPIN passes ``(a * a.conj()).real``, a strided view: the result must not depend on the layout."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(12, 5)) + 1j * rng.normal(size=(12, 5))
    p_view = (a * a.conj()).real
    assert not p_view.flags.c_contiguous
    s = signals(rng, 12)
    np.testing.assert_array_equal(
        spin_kernels.action_map(p_view, s, 0.6), spin_kernels.action_map(p_view.copy(), s, 0.6)
    )


@settings(max_examples=40, deadline=None)
@given(**CASES, name=st.sampled_from(["paper", "trained"]))
def test_mapper_forward(seed: int, n: int, name: str) -> None:
    mapper = load_mapper(name)
    s = signals(np.random.default_rng(seed), n)
    z = s @ mapper.W1.T + mapper.b1
    z = np.maximum(z, 0.0) @ mapper.W2.T + mapper.b2
    z = np.exp(z - z.max(axis=1, keepdims=True))
    np.testing.assert_allclose(mapper(s), z / z.sum(axis=1, keepdims=True), rtol=0, atol=EXACT)
    np.testing.assert_array_equal(mapper(s[0]), mapper(s)[0])


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(**CASES, m=st.integers(1, 6), lattice=st.booleans(), per_agent=st.booleans())
def test_multigoal_ring_slots(seed: int, n: int, m: int, lattice: bool, per_agent: bool) -> None:
    """Against nearest_goal_ranks and the slot formula; a lattice makes agents equidistant from two goals."""
    rng = np.random.default_rng(seed)
    x, goals = rng.uniform(0.0, 100.0, size=(n, 2)), rng.uniform(0.0, 100.0, size=(m, 2))
    if lattice:
        x, goals = np.round(x / 20.0) * 20.0, np.round(goals / 20.0) * 20.0
    estimates = goals + rng.normal(0.0, 0.5, size=(n, m, 2)) if per_agent else goals
    nearest, rank, count = nearest_goal_ranks(x, consensus(estimates))
    angle = 2.0 * np.pi * rank / count
    centre = estimates[np.arange(n), nearest] if per_agent else goals[nearest]
    expected = centre + 6.5 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    np.testing.assert_allclose(ring_slots_multigoal(x, estimates, 6.5), expected, rtol=0, atol=EXACT)
