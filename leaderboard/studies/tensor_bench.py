"""Fig. 3: exact one-site densities of a clique state by MPS contraction vs explicit enumeration.

For each clique state and clique size ``m``, random member amplitudes (seeded by the draw)
are turned into MPS cores with :mod:`spin_policies.tensor`, and the one-site densities are
computed both ways: :func:`~spin_policies.tensor.mps_one_site_densities` (left/right
environments, ``O(m·d·χ³)``) and :func:`~spin_policies.tensor.dense_one_site_densities`
(the ``d**m`` joint tensor). The states:

- ``product``: the prototype's clique MPS (χ = 2, a product state: what SPIN's
  ``coupling="product"`` contracts);
- ``interference``: ``⊗ψ_k + β·⊗φ_k`` with random phases (χ = 2, ``coupling="interference"``);
- ``pairwise``: a random phase coupling ``W(s, s') = exp(i·J·f(s)·f(s'))`` between
  consecutive members, χ = rank W (up to d = 5).

A record per (state, m, draw): ``scenario`` holds the state, ``policy`` is
``"tensor-bench"``, ``n_agents`` the clique size, ``seed`` the draw and ``steps`` the
timing repeats; ``mps_s`` and ``dense_s`` are the best of ``steps`` timings (seconds),
``max_abs_diff`` the largest entry-wise difference of the two answers.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from leaderboard.evaluation.evaluate import provenance
from leaderboard.storage.store import ResultStore, episode_key
from spin_policies import tensor

__all__ = ["STATES", "bench_record", "run_tensor_bench"]

PHYS_DIM = 5
STATES: tuple[str, ...] = ("product", "interference", "pairwise")


def _cores(state: str, m: int, rng: np.random.Generator) -> list[np.ndarray]:
    amps = rng.random((m, PHYS_DIM)) * np.exp(2j * np.pi * rng.random((m, PHYS_DIM)))
    amps /= np.linalg.norm(amps, axis=1, keepdims=True)
    if state == "product":
        return tensor.product_cores(amps)
    if state == "interference":
        theta = 2 * np.pi * rng.random((m, PHYS_DIM))
        return tensor.interference_cores(amps, amps * np.exp(1j * theta), 0.5)
    if state == "pairwise":
        f = rng.normal(size=PHYS_DIM)
        coupling = np.exp(1j * rng.uniform(0.5, 1.5) * np.outer(f, f))
        return tensor.pairwise_coupling_cores(amps, coupling)
    raise ValueError(f"unknown state {state!r}: expected one of {list(STATES)}")


def _best_time(fn: Callable[[], Any], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def bench_record(state: str, m: int, draw: int, repeats: int) -> dict[str, Any]:
    """Time both methods on one random clique state; the record described in the module docstring."""
    rng = np.random.default_rng(np.random.SeedSequence(draw, spawn_key=(m, STATES.index(state))))
    cores = _cores(state, m, rng)
    mps = tensor.mps_one_site_densities(cores)
    dense = tensor.dense_one_site_densities(cores)
    return {
        "scenario": state,
        "policy": "tensor-bench",
        "n_agents": m,
        "seed": draw,
        "steps": repeats,
        "bond_dim": max(c.shape[2] for c in cores),
        "phys_dim": PHYS_DIM,
        "mps_s": _best_time(lambda: tensor.mps_one_site_densities(cores), repeats),
        "dense_s": _best_time(lambda: tensor.dense_one_site_densities(cores), repeats),
        "max_abs_diff": float(np.abs(mps - dense).max()),
        **provenance(),
    }


def run_tensor_bench(
    store: ResultStore,
    sizes: Sequence[int] = (2, 3, 4, 5, 6),
    states: Sequence[str] = STATES,
    draws: Sequence[int] = (0, 1, 2),
    repeats: int = 20,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run the benchmark cells that ``store`` lacks (serially: these are timings) and return all of them."""
    for s in states:
        if s not in STATES:
            raise ValueError(f"unknown clique state {s!r}: expected one of {list(STATES)}")
    for m in sizes:
        if not 1 <= int(m) <= 9:
            raise ValueError(f"clique size {m} is invalid: expected 1 … 9 (enumeration holds 5**m amplitudes)")
    records, _ = store.load(strict=False)
    by_key = {episode_key(r): r for r in records if r.get("policy") == "tensor-bench"}
    cells = [(s, int(m), int(d)) for s in states for m in sizes for d in draws]

    def key(cell: tuple[str, int, int]) -> Any:
        return episode_key(
            {"scenario": cell[0], "policy": "tensor-bench", "n_agents": cell[1], "seed": cell[2], "steps": repeats}
        )

    for cell in tqdm(
        [c for c in cells if key(c) not in by_key], desc="tensor-bench", unit="cell", disable=not progress, leave=False
    ):
        record = bench_record(*cell, repeats)
        store.append(record)
        by_key[key(cell)] = record
    return [by_key[key(c)] for c in cells]
