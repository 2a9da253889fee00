"""What the sandbox of third-party policies costs: start-up per host and time per step.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/sandbox_overhead.py [--starts 10] [--steps 300] [--n 10]

Three ways to run the same controller (APF, wrapped as a ``module:factory`` written to a
temporary folder) on Tracking:

- ``in-process``: built here and called directly (what ``evaluate(factory)`` does; no host);
- ``host, not isolated``: a policy host with its own session, limits and scratch folder, but
  no Landlock and no capability drop (``PolicyLimits(isolate=False)``);
- ``host, confined``: the full sandbox (``PolicyLimits()``), as every sweep runs it.

Start-up is from starting the host to the end of its module's import (the handshake), the
median over ``--starts`` hosts; per step is the median ``act`` round trip over ``--steps``
steps (observations out, checked actions back), after a reset. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import spin_envs
import spin_policies
from leaderboard.sandbox import landlock
from leaderboard.sandbox.confine import PolicyLimits
from leaderboard.sandbox.host import Deadline, PolicyHost, RemotePolicy
from leaderboard.sandbox.view import EnvDescription, PolicyEnvView

MODULE = "import spin_policies\n\n\ndef make(view):\n    return spin_policies.make('apf', view)\n"


def _step_times(policy: object, env: object, steps: int) -> list[float]:
    obs, _ = env.reset(seed=0)  # type: ignore[attr-defined]
    policy.reset(1)  # type: ignore[attr-defined]
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        actions = policy.act(obs)  # type: ignore[attr-defined]
        times.append(time.perf_counter() - t0)
        obs, *_ = env.step(actions)  # type: ignore[attr-defined]
    return times


def _host_rows(limits: PolicyLimits, starts: int, env: object, steps: int) -> tuple[float, float]:
    startup = []
    for _ in range(starts):
        t0 = time.perf_counter()
        host = PolicyHost("sandbox_bench_policy:make", limits)
        host.handshake(Deadline.after(120))
        startup.append(time.perf_counter() - t0)
        host.close()
    host = PolicyHost("sandbox_bench_policy:make", limits)
    try:
        remote = RemotePolicy(host, EnvDescription.of(env), Deadline.after(600))
        per_step = statistics.median(_step_times(remote, env, steps))
    finally:
        host.close()
    return statistics.median(startup), per_step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--starts", type=int, default=10, help="hosts started per row (default: 10)")
    parser.add_argument("--steps", type=int, default=300, help="steps timed per row (default: 300)")
    parser.add_argument("--n", type=int, default=10, help="swarm size (default: 10)")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="spin-bench-sandbox-"))
    (folder / "sandbox_bench_policy.py").write_text(MODULE)
    sys.path.insert(0, str(folder))
    env = spin_envs.make("tracking", n_agents=args.n, max_cycles=args.steps + 1)
    local = spin_policies.make("apf", PolicyEnvView(EnvDescription.of(env)))
    in_process = statistics.median(_step_times(local, env, args.steps))
    rows = [("in-process", float("nan"), in_process)]
    rows.append(("host, not isolated", *_host_rows(PolicyLimits(isolate=False), args.starts, env, args.steps)))
    rows.append(("host, confined", *_host_rows(PolicyLimits(), args.starts, env, args.steps)))
    print(
        f"Tracking, N = {args.n}, Landlock ABI {landlock.abi()}; medians over {args.starts} starts, {args.steps} steps\n"
    )
    print("| how | start-up (ms) | per step (µs) | per step over in-process (µs) |")
    print("|---|---:|---:|---:|")
    for how, start, step in rows:
        shown = "—" if np.isnan(start) else f"{1e3 * start:.1f}"
        print(f"| {how} | {shown} | {1e6 * step:.0f} | {1e6 * (step - in_process):+.0f} |")


if __name__ == "__main__":
    main()
