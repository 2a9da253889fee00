"""Batched throughput with faults on against the plain world, side by side.

A *team-step* is one step of one copy (all ``N`` agents), timed through the Gymnasium
vector env (``spin_envs.make_vec``), observations included. Each fault runs alone at the
level given, then all five at once, beside the plain world of the same scenario, size and
batch. The episode is the timed block (``max_cycles = --steps``), so the onsets of failures
and stalls fall inside it; a copy whose agents have all failed is restarted inside the block,
which is part of what the faults cost. Actions are drawn before the clock starts; each figure
is the best of ``--repeats`` blocks, on ``--threads`` threads (default one, as
``benchmarks/vec_step.py``) (the least disturbed by other load on a shared machine),
by wall time and by the process's CPU time (less disturbed still).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/fault_step.py
    OMP_NUM_THREADS=1 python benchmarks/fault_step.py --scenario coverage --n-agents 50 --envs 64 256
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

import spin_envs

#: The level each fault is timed at (the middle of the faults study's grid).
LEVELS: dict[str, dict[str, Any]] = {
    "attrition_rate": {"attrition_rate": 0.3},
    "stuck_rate": {"stuck_rate": 0.3},
    "byzantine_rate": {"byzantine_rate": 0.3},
    "obs_delay": {"obs_delay": 3},
    "link_loss": {"link_loss": 0.3},
    "all five": {"attrition_rate": 0.3, "stuck_rate": 0.3, "byzantine_rate": 0.3, "obs_delay": 3, "link_loss": 0.3},
}


def rate(
    scenario: str, n: int, e: int, steps: int, repeats: int, faults: dict[str, Any], threads: int = 1
) -> tuple[float, float]:
    """Best team-steps per second over ``repeats`` episodes of ``steps`` steps: by wall and by process CPU time."""
    env = spin_envs.make_vec(scenario, num_envs=e, n_agents=n, max_cycles=steps, threads=threads, **faults)
    actions = np.random.default_rng(0).random((steps, e, n, 5))
    env.reset(seed=0)
    for t in range(min(steps, 3)):  # compile the kernels off the clock
        env.step(actions[t])
    wall = cpu = float("inf")
    for block in range(repeats):
        env.reset(seed=block)
        start, start_cpu = time.perf_counter(), time.process_time()
        for t in range(steps):
            env.step(actions[t])
        wall, cpu = min(wall, time.perf_counter() - start), min(cpu, time.process_time() - start_cpu)
    return e * steps / wall, e * steps / cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="tracking")
    parser.add_argument("--n-agents", type=int, default=10)
    parser.add_argument("--envs", type=int, nargs="+", default=[64, 256])
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="threads of the world's kernels (default 1; the fault kernels run on one)",
    )
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    args = parser.parse_args(argv)
    rows = []
    print(f"{args.scenario}, N = {args.n_agents}, best of {args.repeats} episodes of {args.steps} steps")
    print("team-steps per second by wall time [by process CPU time]; slowdown = plain / faults")
    print(f"{'fault':>16} {'E':>5} {'plain /s':>20} {'faults /s':>20} {'slowdown':>15}")
    for e in args.envs:
        plain, plain_cpu = rate(args.scenario, args.n_agents, e, args.steps, args.repeats, {}, args.threads)
        for name, levels in LEVELS.items():
            faulty, faulty_cpu = rate(args.scenario, args.n_agents, e, args.steps, args.repeats, levels, args.threads)
            slow, slow_cpu = plain / faulty, plain_cpu / faulty_cpu
            rows.append(
                {"fault": name, "envs": e, "plain": plain, "faults": faulty, "slowdown": slow}
                | {"plain_cpu": plain_cpu, "faults_cpu": faulty_cpu, "slowdown_cpu": slow_cpu}
            )
            print(
                f"{name:>16} {e:>5} {plain:>9.0f} [{plain_cpu:>8.0f}] {faulty:>9.0f} [{faulty_cpu:>8.0f}] "
                f"{slow:>5.2f}x [{slow_cpu:.2f}x]"
            )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"scenario": args.scenario, "n_agents": args.n_agents, "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
