"""SPIN ``act`` alone and ``act`` + env step, ms per control step, for N = 10 … 10,000.

Run from the repository root::

    OMP_NUM_THREADS=1 python benchmarks/policy_step.py
    OMP_NUM_THREADS=1 python benchmarks/policy_step.py --scenario coverage --sizes 10 100

The default SPIN (``coupling="product"``, ``contraction="auto"``: the product state's
one-site densities in closed form) is timed first, then ``contraction="full"``, which
builds and contracts every clique's MPS and reconciles (the paper's pipeline as designed;
the two give the same actions to 1e-12). ``--coupling interference`` times the entangled
clique state, which is contracted under either option. The env runs its default config
(``exclusion="sequential"``). N ≤ 100 run in the paper's 100 × 100 arena, larger N at ten
times the paper's density (``arena_size = 100·√(N/100)``).

``act`` alone is timed on one recorded sequence of observations (the default policy's
closed loop), the same for every option; ``act`` + step is the closed loop from the same
reset. Each is repeated ``--repeats`` rounds, the options interleaved within a round so
that load from other jobs on a shared machine falls on all of them alike; the table gives
the minimum and the median over rounds of the mean ms per step. The clock is the process's
CPU time (``--clock cpu``, as in ``benchmarks/tensor_core.py``: other jobs' time slices do
not count; run with ``OMP_NUM_THREADS=1`` so that it is single-core time) or the wall
clock (``--clock wall``).
Targets on a 2-core CPU (act + step, default): N = 10 ≤ 0.37 ms; N = 100 ≤ 2.6 ms;
N = 10,000 ≤ 0.25 s; growth from 1,000 to 10,000 ≤ N^1.2.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np

import spin_envs
from spin_policies.base import BasePolicy
from spin_policies.spin import SpinPolicy

CONTRACTIONS = ("auto", "full")
Clock = Callable[[], float]
CLOCKS: dict[str, Clock] = {"cpu": time.process_time, "wall": time.perf_counter}


def arena_for(n: int) -> float:
    """The paper's arena up to N = 100, ten times the paper's density above."""
    return 100.0 if n <= 100 else 100.0 * math.sqrt(n / 100)


def steps_for(n: int) -> int:
    return 200 if n <= 10 else 100 if n <= 100 else 20 if n <= 1000 else 5


def make_env(scenario: str, n: int) -> spin_envs.SwarmEnv:
    return spin_envs.make(scenario, n_agents=n, arena_size=arena_for(n), reward_mode="zero", max_cycles=100_000)


def record_observations(scenario: str, n: int, steps: int) -> list[np.ndarray]:
    """The default SPIN's closed loop from ``reset(seed=0)``: ``steps`` stacked observations."""
    env = make_env(scenario, n)
    policy = SpinPolicy.for_env(env)
    base = env.unwrapped
    obs = base.reset_arrays(seed=0)
    sequence = []
    for _ in range(steps):
        sequence.append(obs)
        obs, _, _ = base.step_arrays(policy.act_array(obs))
    return sequence


def time_act(policy: BasePolicy, sequence: Sequence[np.ndarray], clock: Clock) -> float:
    """Mean seconds per ``act_array`` over the sequence, from a reset policy."""
    policy.reset(seed=0)
    start = clock()
    for obs in sequence:
        policy.act_array(obs)
    return (clock() - start) / len(sequence)


def time_loop(env: spin_envs.SwarmEnv, policy: BasePolicy, steps: int, clock: Clock) -> float:
    """Mean seconds per ``act_array`` + ``step_arrays`` in closed loop from ``reset(seed=0)``."""
    base = env.unwrapped
    obs = base.reset_arrays(seed=0)
    policy.reset(seed=0)
    start = clock()
    for _ in range(steps):
        obs, _, _ = base.step_arrays(policy.act_array(obs))
    return (clock() - start) / steps


def bench_size(scenario: str, n: int, coupling: str, repeats: int, clock: Clock) -> dict[str, dict[str, list[float]]]:
    """Per contraction option: ``{"act": [s per step per round], "loop": [...]}``."""
    steps = steps_for(n)
    sequence = record_observations(scenario, n, steps)
    env = make_env(scenario, n)
    policies = {c: SpinPolicy.for_env(env, coupling=coupling, contraction=c) for c in CONTRACTIONS}
    for policy in policies.values():  # warm-up: caches, lazy imports, first-call allocations
        time_act(policy, sequence[:2], clock)
        time_loop(env, policy, 2, clock)
    out: dict[str, dict[str, list[float]]] = {c: {"act": [], "loop": []} for c in CONTRACTIONS}
    for _ in range(repeats):
        for c, policy in policies.items():
            out[c]["act"].append(time_act(policy, sequence, clock))
            out[c]["loop"].append(time_loop(env, policy, steps, clock))
    return out


def cell(times: list[float]) -> str:
    return f"{min(times) * 1e3:.3f} / {statistics.median(times) * 1e3:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    names = spin_envs.scenario_names()
    parser.add_argument("--scenario", default=names[0], choices=names, help="scenario name (default: %(default)s)")
    parser.add_argument("--coupling", default="product", choices=("product", "interference"), help="SPIN coupling")
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000], help="swarm sizes N")
    parser.add_argument("--repeats", type=int, default=7, help="timing rounds per size (fewer above N = 1,000)")
    parser.add_argument("--clock", default="cpu", choices=tuple(CLOCKS), help="process CPU time or wall clock")
    args = parser.parse_args()
    threads = os.environ.get("OMP_NUM_THREADS", "unset")
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"SPIN (coupling={args.coupling}) on {args.scenario}, env default config; OMP_NUM_THREADS={threads}")
    print(f"ms per step ({args.clock} clock), min / median over rounds; load average at start {load}")
    print()
    print("| N | arena | act, auto | act + step, auto | act, full | act + step, full |")
    print("|---:|---:|---:|---:|---:|---:|")
    best_loop: dict[int, float] = {}
    for n in args.sizes:
        repeats = args.repeats if n <= 1000 else max(1, min(args.repeats, 3))
        res = bench_size(args.scenario, n, args.coupling, repeats, CLOCKS[args.clock])
        best_loop[n] = min(res["auto"]["loop"])
        row = " | ".join(cell(res[c][k]) for c in CONTRACTIONS for k in ("act", "loop"))
        print(f"| {n:,} | {arena_for(n):.0f} | {row} |", flush=True)
    if 1000 in best_loop and 10000 in best_loop:
        exponent = math.log(best_loop[10000] / best_loop[1000]) / math.log(10)
        print(f"\ngrowth 1,000 → 10,000 (act + step, auto, min): N^{exponent:.2f}")


if __name__ == "__main__":
    main()
