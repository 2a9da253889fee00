"""Clique-MPS one-site densities vs explicit enumeration of the joint tensor (paper Fig. 3).

For each clique size m and bond dimension χ, random complex cores (phys_dim 5, interior
bonds ``min(χ, d**k, d**(m - k))``, the largest useful rank) are reduced to their m one-site
density matrices twice: by :func:`spin_policies.tensor.mps_one_site_densities` (left/right
environments, O(m·d·χ³)) and by :func:`spin_policies.tensor.dense_one_site_densities` (the
full ``d**m`` tensor, then partial traces). The two are checked equal, then timed with
``timeit`` (best of ``repeats`` rounds, each of ~0.2 s per case) on the process's CPU clock
(``time.process_time``), so that other jobs on a shared machine do not inflate the times;
run it with ``OMP_NUM_THREADS=1`` so that CPU time is single-core time. Run from the repository root::

    OMP_NUM_THREADS=1 python benchmarks/tensor_core.py

:func:`run_tensor_bench` returns the rows for reuse (e.g. by the leaderboard CLI).
"""

from __future__ import annotations

import argparse
import time
import timeit
from collections.abc import Sequence

import numpy as np

from spin_policies.tensor import dense_one_site_densities, mps_one_site_densities

__all__ = ["format_table", "run_tensor_bench"]


def _random_cores(rng: np.random.Generator, size: int, bond_dim: int, phys_dim: int) -> list[np.ndarray]:
    bonds = [1] + [min(bond_dim, phys_dim**k, phys_dim ** (size - k)) for k in range(1, size)] + [1]
    return [
        rng.normal(size=(bonds[k], phys_dim, bonds[k + 1])) + 1j * rng.normal(size=(bonds[k], phys_dim, bonds[k + 1]))
        for k in range(size)
    ]


def run_tensor_bench(
    sizes: Sequence[int] = range(2, 9),
    bond_dims: Sequence[int] = (2, 8),
    *,
    phys_dim: int = 5,
    repeats: int = 5,
    seed: int = 0,
) -> list[dict[str, float | int]]:
    """Time MPS against dense enumeration for every (size, bond_dim).

    Args:
        sizes: clique sizes m (each >= 1).
        bond_dims: bond dimensions χ (each >= 1).
        phys_dim: local dimension d.
        repeats: timing rounds over all cases; the best round of each case is kept.
        seed: seed of the random cores.

    Returns:
        One dict per (size, bond_dim) with keys ``size, bond_dim, phys_dim, mps_s, dense_s,
        speedup, max_abs_diff`` (times in seconds per call).

    Raises:
        AssertionError: if the two methods disagree beyond 1e-10.
    """
    if min(sizes) < 1 or min(bond_dims) < 1 or phys_dim < 1 or repeats < 1:
        raise ValueError(
            f"sizes, bond_dims, phys_dim and repeats must be >= 1, got {list(sizes)}, {list(bond_dims)}, "
            f"{phys_dim}, {repeats}"
        )
    rng = np.random.default_rng(seed)
    cases = []
    for bond_dim in bond_dims:
        for size in sizes:
            cores = _random_cores(rng, size, bond_dim, phys_dim)
            diff = float(np.abs(mps_one_site_densities(cores) - dense_one_site_densities(cores)).max())
            assert diff < 1e-10, f"MPS and dense densities differ by {diff} at size {size}, bond_dim {bond_dim}"
            timers = [
                timeit.Timer(lambda c=cores, f=f: f(c), timer=time.process_time)
                for f in (mps_one_site_densities, dense_one_site_densities)
            ]
            cases.append((size, bond_dim, diff, [(t, t.autorange()[0]) for t in timers]))
    # Rounds sweep every case in turn, so a burst of load on a shared machine spoils one
    # round of a case rather than all its repeats; the best round is kept.
    best = [[float("inf")] * 2 for _ in cases]
    for _ in range(repeats):
        for i, (*_, timed) in enumerate(cases):
            for j, (timer, number) in enumerate(timed):
                best[i][j] = min(best[i][j], timer.timeit(number) / number)
    return [
        {
            "size": size,
            "bond_dim": bond_dim,
            "phys_dim": phys_dim,
            "mps_s": mps_s,
            "dense_s": dense_s,
            "speedup": dense_s / mps_s,
            "max_abs_diff": diff,
        }
        for (size, bond_dim, diff, _), (mps_s, dense_s) in zip(cases, best, strict=True)
    ]


def format_table(rows: Sequence[dict[str, float | int]]) -> str:
    """The rows as a Markdown table (times in microseconds)."""
    lines = [
        "| clique size | χ | d^m | MPS (µs) | enumeration (µs) | speedup | max abs diff |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['size']} | {r['bond_dim']} | {int(r['phys_dim']) ** int(r['size'])} | {r['mps_s'] * 1e6:.1f} | "
            f"{r['dense_s'] * 1e6:.1f} | {r['speedup']:.1f}× | {r['max_abs_diff']:.1e} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: print the Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(range(2, 9)), help="clique sizes")
    parser.add_argument("--bond-dims", type=int, nargs="+", default=[2, 8], help="bond dimensions χ")
    parser.add_argument("--phys-dim", type=int, default=5, help="local dimension d")
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats (best kept)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random cores")
    args = parser.parse_args(argv)
    rows = run_tensor_bench(args.sizes, args.bond_dims, phys_dim=args.phys_dim, repeats=args.repeats, seed=args.seed)
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
