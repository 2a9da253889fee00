"""SPIN act + env step, per step, for N = 10 … 10,000.

Run: ``OMP_NUM_THREADS=1 python benchmarks/policy_step.py``. Prints ms per step for
SPIN's ``act`` alone and for ``act`` + env ``step`` (the full loop, with each of the env's
two body-exclusion modes), at the paper's density for N = 10 and at a crowded density (``arena_size = 100·√(N/100)``, ten times
the paper's density) for larger N, and the growth exponent from 1,000 to 10,000.
Targets on a 2-core CPU: N = 100 ≤ 4 ms; N = 10,000 ≤ 0.25 s; growth ≤ N^1.2.
"""

from __future__ import annotations

import argparse
import math
import time

import spin_envs
import spin_policies


def time_loop(scenario: str, n: int, coupling: str, steps: int, exclusion: str) -> tuple[float, float]:
    """Mean seconds per step of ``act`` and of ``act`` + ``step_arrays``."""
    arena = 100.0 if n <= 10 else 100.0 * math.sqrt(n / 100)
    env = spin_envs.make(
        scenario, n_agents=n, arena_size=arena, reward_mode="zero", max_cycles=10_000, exclusion=exclusion
    )
    policy = spin_policies.make("spin", env, coupling=coupling)
    base = env.unwrapped
    obs = base.reset_arrays(seed=0)
    policy.reset(seed=0)
    policy.act_array(obs)  # warm-up
    act_time = loop_time = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        actions = policy.act_array(obs)
        t1 = time.perf_counter()
        obs, _, _ = base.step_arrays(actions)
        t2 = time.perf_counter()
        act_time += t1 - t0
        loop_time += t2 - t0
    return act_time / steps, loop_time / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    names = spin_envs.scenario_names()
    parser.add_argument("--scenario", default=names[0], choices=names, help="scenario name (default: %(default)s)")
    parser.add_argument("--coupling", default="product", choices=("product", "interference"), help="SPIN coupling")
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000], help="swarm sizes N")
    args = parser.parse_args()
    rows = []
    print(f"SPIN ({args.coupling}) on {args.scenario}: ms per step (wall clock)")
    print("| N | arena | SPIN act | act + env step (sequential) | act + env step (vectorized) |")
    print("|---:|---:|---:|---:|---:|")
    for n in args.sizes:
        steps = 200 if n <= 100 else (40 if n <= 1000 else 10)
        act, loop = time_loop(args.scenario, n, args.coupling, steps, "sequential")
        _, loop_vec = time_loop(args.scenario, n, args.coupling, steps, "vectorized")
        arena = 100.0 if n <= 10 else 100.0 * math.sqrt(n / 100)
        rows.append((n, loop_vec))
        print(f"| {n:,} | {arena:.0f} | {act * 1e3:.2f} | {loop * 1e3:.2f} | {loop_vec * 1e3:.2f} |")
    big = [r for r in rows if r[0] in (1000, 10000)]
    if len(big) == 2:
        exponent = math.log(big[1][1] / big[0][1]) / math.log(10)
        print(f"growth 1,000 → 10,000 (act + vectorized step): N^{exponent:.2f}")


if __name__ == "__main__":
    main()
