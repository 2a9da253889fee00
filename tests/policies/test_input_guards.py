"""SPIN's tensor layer and reconciliation refuse bad inputs from the rejecting side, naming them.

Each case is one step outside its guard, with the exact message; the step inside passes.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from spin_policies import mapper as MP
from spin_policies import reconcile as R
from spin_policies import targets as TG
from spin_policies import tensor as T

AMPS = np.ones((2, 3, 2), complex) / np.sqrt(2)  # (B = 2 cliques, m = 3 members, d = 2)
CORE = np.ones((1, 2, 1), complex)  # one open-boundary core (bond_left, phys_dim, bond_right)
RHO = np.eye(2, dtype=complex) / 2

GUARDS: list[tuple[str, Callable[[], Any], str]] = [
    ("no cores", lambda: T.mps_one_site_densities([]), "cores must be a non-empty list of arrays, got 0 cores"),
    ("left bond", lambda: T.mps_one_site_densities([np.ones((2, 2, 1), complex)]),
     "cores[0] must have bond_left = 1 (open boundary), got 2"),
    ("right bond", lambda: T.mps_one_site_densities([CORE, np.ones((1, 2, 3), complex)]),
     "cores[1] must have bond_right = 1 (open boundary), got 3"),
    ("phys dims", lambda: T.mps_one_site_densities([np.ones((1, 2, 1)), np.ones((1, 3, 1))]),
     "cores[1] has phys_dim 3, but cores[0] has 2"),
    ("batch sizes", lambda: T.mps_one_site_densities_batched([np.ones((2, 1, 2, 1)), np.ones((3, 1, 2, 1))]),
     "cores[1] has batch size 3, but cores[0] has 2"),
    ("phi shape", lambda: T.interference_cores_batched(AMPS, AMPS[:, :2], 1.0),
     "phi must have the shape of psi (2, 3, 2), got (2, 2, 2)"),
    ("beta vector", lambda: T.interference_cores(AMPS[0], AMPS[0], np.ones(2)), "beta must be a complex scalar, got shape (2,)"),
    ("rtol 1", lambda: T.pairwise_coupling_cores_batched(AMPS, np.ones((2, 2)), rtol=1.0), "rtol must be in [0, 1), got 1.0"),
    ("rtol < 0", lambda: T.pairwise_coupling_cores_batched(AMPS, np.ones((2, 2)), rtol=-1e-12),
     "rtol must be in [0, 1), got -1e-12"),
    ("max_bond 0", lambda: T.pairwise_coupling_cores_batched(AMPS, np.ones((2, 2)), max_bond=0),
     "max_bond must be a positive int or None, got 0"),
    ("max_bond float", lambda: T.pairwise_coupling_cores_batched(AMPS, np.ones((2, 2)), max_bond=2.0),
     "max_bond must be a positive int or None, got 2.0"),
    ("coupling 1-D", lambda: T.pairwise_coupling_cores(AMPS[0], np.ones(2)),
     "coupling must have shape (d, d) or (m - 1, d, d), got (2,)"),
    ("coupling NaN", lambda: T.pairwise_coupling_cores_batched(AMPS, np.full((2, 2), np.nan)),
     "coupling must be finite with one of the shapes [(2, 2), (2, 2, 2), (2, 2, 2, 2)], got (2, 2)"),
    ("rho not square", lambda: R.project_psd_unit_trace(np.ones((2, 3))), "rho must have shape (..., d, d) with d >= 1, got (2, 3)"),
    ("rho d = 0", lambda: R.project_psd_unit_trace(np.ones((0, 0))), "rho must have shape (..., d, d) with d >= 1, got (0, 0)"),
    ("cliques 3-D", lambda: R.reconcile_batched(np.stack([RHO] * 2), np.ones((2, 2))),
     "rho_cliques must be (A, C, d, d) and amplitudes (A, d); got (2, 2, 2) and (2, 2)"),
    ("mask shape", lambda: R.reconcile_batched(np.stack([[RHO] * 3] * 2), np.ones((2, 2)), mask=np.ones((2, 2), bool)),
     "mask must have shape (2, 3), got (2, 2)"),
    ("floor 0", lambda: R.reconcile_batched(np.stack([[RHO] * 3] * 2), np.ones((2, 2)), weight_floor=0.0),
     "need max_iter >= 0, tol >= 0, weight_floor > 0; got 24, 1e-06, 0.0"),
    ("one agent 4-D", lambda: R.reconcile(np.stack([[RHO]]), np.ones(2)), "rho_cliques must have shape (C, d, d), got (1, 1, 2, 2)"),
    ("ids 2-D", lambda: R.group_by_agent(np.zeros((1, 1), int), np.stack([RHO]), 2),
     "agent_ids must be (K,) and rhos (K, d, d); got (1, 1) and (1, 2, 2)"),
    ("id = n_agents", lambda: R.group_by_agent(np.array([0, 2]), np.stack([RHO] * 2), 2),
     "agent_ids must lie in [0, 2), got range [0, 2]"),
    ("id < 0", lambda: R.group_by_agent(np.array([-1, 1]), np.stack([RHO] * 2), 2),
     "agent_ids must lie in [0, 2), got range [-1, 1]"),
    ("beta NaN", lambda: T.interference_cores_batched(AMPS, AMPS, complex(np.nan, 0)),
     "beta must be a finite scalar or an array of shape (2,), got ()"),
    ("mapper name", lambda: MP.load_mapper("better"), "name must be 'paper' or 'trained', got 'better'"),
    ("signal 3-D", lambda: MP.load_mapper()(np.zeros((1, 1, 2))), "signal must have shape (N, 2) or (2,), got (1, 1, 2)"),
    ("signal width", lambda: MP.load_mapper().logits(np.zeros((4, 3))), "signal must have shape (N, 2) or (2,), got (4, 3)"),
    ("offsets 1-D", lambda: MP.mapper_targets(np.zeros(2)), "offsets must have shape (N, 2), got (2,)"),
    ("targets 4-D", lambda: TG.consensus(np.zeros((1, 1, 1, 2))), "targets has shape (1, 1, 1, 2): expected (M, 2) or (N, M, 2)"),
    ("positions 3 wide", lambda: TG.anchor_ranking(np.zeros((2, 3)), np.zeros((1, 2))), "positions has shape (2, 3): expected (N, 2)"),
    ("ring target", lambda: TG.tracking_ring(np.zeros((3, 2)), 2, 1.0), "target has shape (3, 2): expected (2,) or (2, 2)"),
    ("anchors 3-D", lambda: TG.anchor_ranking(np.zeros((2, 2)), np.zeros((2, 1, 2))), "anchors has shape (2, 1, 2): expected (M, 2) with M >= 1"),
    ("anchors empty", lambda: TG.anchor_ranking(np.zeros((2, 2)), np.zeros((0, 2))), "anchors has shape (0, 2): expected (M, 2) or (N=2, M, 2) with M >= 1"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "call", "message"), GUARDS, ids=[g[0] for g in GUARDS])
def test_a_bad_input_is_refused_naming_it(case: str, call: Callable[[], Any], message: str) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        call()


def test_one_step_inside_each_guard_passes() -> None:
    assert len(T.pairwise_coupling_cores_batched(AMPS, np.ones((2, 2)), rtol=0.0, max_bond=1)) == 3
    assert len(T.pairwise_coupling_cores_batched(AMPS, np.ones((2, 2)), rtol=np.nextafter(1.0, 0.0))) == 3
    assert T.mps_one_site_densities([CORE, CORE]).shape == (2, 2, 2)
    assert R.project_psd_unit_trace(np.ones((1, 1))).shape == (1, 1)  # d = 1
    grouped, valid = R.group_by_agent(np.array([0, 1]), np.stack([RHO] * 2), 2)  # ids exactly 0 and n_agents - 1
    assert grouped.shape == (2, 1, 2, 2) and valid.all()
    out = R.reconcile_batched(np.stack([[RHO] * 3] * 2), np.ones((2, 2)), max_iter=0, tol=0.0, weight_floor=1e-300)
    assert out.shape == (2, 2, 2)
    assert MP.load_mapper()(np.zeros(2)).shape == (5,) and MP.mapper_targets(np.zeros((1, 2))).shape == (1, 5)
    assert TG.anchor_ranking(np.zeros((2, 2)), np.ones((1, 2))).tolist() == [0]  # M = 1
    assert TG.tracking_ring(np.zeros((2, 2)), 2, 1.0).shape == TG.tracking_ring(np.zeros(2), 2, 1.0).shape == (2, 2)
