"""Batched-world throughput on one thread and on every thread, against VMAS and JaxMARL, side by side.

A *team-step* is one step of one copy (all ``N`` agents). spin-bench is timed through the
Gymnasium vector env (``spin_envs.make_vec``), observations included, Tracking, vectorized
exclusion (and the sequential one on one thread), with ``threads=1`` and with every thread
numba may use (``NUMBA_NUM_THREADS``, by default the machine's cores); VMAS 1.5
``simple_spread`` through ``env.step`` on the CPU, one torch thread; JaxMARL's MPE
``simple_spread`` (``SimpleSpreadMPE``) through a jitted, vmapped ``env.step`` and a
``lax.scan`` rollout on one XLA thread, in a separate interpreter (``--jaxmarl-python``, or
this one when it has ``jaxmarl``: JaxMARL pins an older Gymnasium, so it usually lives in an
environment of its own). VMAS is timed only up to ``--vmas-max-pairs`` agent pairs
``E × N²`` (its step is quadratic in ``N``: minutes beyond), so that the default run stays short.

Actions are drawn before the clock starts and episodes never end inside a timed block
(resets off the clock, as VMAS, whose ``step`` never resets). Each figure is the best of
``--repeats`` blocks: the least disturbed by other load on a shared machine. The process
CPU time of the same block is printed beside the wall figure.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/vec_step.py
    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=4 python benchmarks/vec_step.py --jaxmarl-python /path/to/venv/bin/python
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import spin_envs

JAX_SCRIPT = r"""
import json, sys, time
import jax, jax.numpy as jnp
from jaxmarl.environments.mpe import SimpleSpreadMPE
n, sizes, steps, repeats = int(sys.argv[1]), json.loads(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
env = SimpleSpreadMPE(num_agents=n, num_landmarks=n, max_steps=10**6)
out = {}
for e in sizes:
    keys = jax.random.split(jax.random.PRNGKey(0), e)
    obs, state = jax.vmap(env.reset)(keys)
    acts = {a: jax.random.uniform(jax.random.PRNGKey(i), (steps, e, 5)) for i, a in enumerate(env.agents)}
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0)))
    def rollout(state, key):
        def body(carry, t):
            s, k = carry
            k, sub = jax.random.split(k)
            a = {name: acts[name][t] for name in env.agents}
            _, s, r, _, _ = jax.vmap(env.step, in_axes=(0, 0, 0))(jax.random.split(sub, e), s, a)
            return (s, k), r[env.agents[0]].sum()
        return jax.lax.scan(body, (state, key), jnp.arange(steps))
    scan = jax.jit(rollout)
    step_keys = jax.random.split(jax.random.PRNGKey(1), e)
    a0 = {name: acts[name][0] for name in env.agents}
    jax.block_until_ready(step(step_keys, state, a0))
    jax.block_until_ready(scan(state, jax.random.PRNGKey(2)))
    best_step = best_scan = float("inf")
    for _ in range(repeats):
        s, t0 = state, time.perf_counter()
        for t in range(steps):
            _, s, r, _, _ = step(step_keys, s, {name: acts[name][t] for name in env.agents})
        jax.block_until_ready(r)
        best_step = min(best_step, (time.perf_counter() - t0) / steps)
        t0 = time.perf_counter()
        jax.block_until_ready(scan(state, jax.random.PRNGKey(2)))
        best_scan = min(best_scan, (time.perf_counter() - t0) / steps)
    out[str(e)] = {"step": e / best_step, "scan": e / best_scan}
print(json.dumps({"jax": jax.__version__, "rates": out}))
"""


def best_of(block: Callable[[], None], steps: int, repeats: int) -> tuple[float, float]:
    """Best wall and CPU seconds per step over ``repeats`` blocks of ``steps`` steps."""
    wall = cpu = float("inf")
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        block()
        wall = min(wall, (time.perf_counter() - w0) / steps)
        cpu = min(cpu, (time.process_time() - c0) / steps)
    return wall, cpu


def time_spin(e: int, n: int, exclusion: str, steps: int, repeats: int, threads: int = 1) -> tuple[float, float]:
    """Team-steps/s (wall, CPU) of ``make_vec("spin/Tracking-v0")`` at ``E`` copies of ``N`` agents."""
    side = 100.0 * (n / 10) ** 0.5 if n > 10 else 100.0
    vec = spin_envs.make_vec(
        "spin/Tracking-v0", num_envs=e, n_agents=n, arena_size=side, exclusion=exclusion, max_cycles=10**9,
        threads=threads,
    )  # fmt: skip
    vec.reset(seed=0)
    actions = np.random.default_rng(0).random((steps, e, n, 5)).astype(np.float32)
    vec.step(actions[0])  # compiled kernels are loaded before the clock starts

    def block() -> None:
        for t in range(steps):
            vec.step(actions[t])

    wall, cpu = best_of(block, steps, repeats)
    return e / wall, e / cpu


def time_vmas(e: int, n: int, steps: int, repeats: int) -> tuple[float, float]:
    """Team-steps/s (wall, CPU) of VMAS ``simple_spread`` on the CPU."""
    import torch
    import vmas

    torch.set_num_threads(1)
    env = vmas.make_env("simple_spread", num_envs=e, device="cpu", continuous_actions=True, n_agents=n, seed=0)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    actions = [[torch.rand(e, 2, generator=gen) * 2 - 1 for _ in range(n)] for _ in range(steps)]
    env.step(actions[0])

    def block() -> None:
        for t in range(steps):
            env.step(actions[t])

    wall, cpu = best_of(block, steps, repeats)
    return e / wall, e / cpu


def time_jaxmarl(python: str, n: int, sizes: list[int], steps: int, repeats: int) -> dict[str, Any]:
    """JaxMARL rates (team-steps/s) per ``E``, from a separate interpreter with JaxMARL installed."""
    env = {**os.environ, "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"}
    done = subprocess.run(
        [python, "-c", JAX_SCRIPT, str(n), json.dumps(sizes), str(steps), str(repeats)],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def plot(rows: list[dict[str, Any]], path: str) -> None:
    """Team-steps/s against ``E`` at ``N = 10`` on log–log axes, one line per implementation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in rows if r["N"] == 10]
    e = [r["E"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    series = {
        "spin-bench, one thread": [r["one"][0] for r in rows],
        f"spin-bench, {rows[0]['threads']} threads": [r["all"][0] for r in rows],
    }
    if all(r["vmas"] for r in rows):
        series["VMAS 1.5 simple_spread"] = [r["vmas"][0] for r in rows]
    if all(r["jaxmarl"] for r in rows):
        series["JaxMARL simple_spread, jitted step"] = [r["jaxmarl"]["step"] for r in rows]
        series["JaxMARL simple_spread, lax.scan"] = [r["jaxmarl"]["scan"] for r in rows]
    for label, ys in series.items():
        ax.plot(e, ys, marker="o", ls="--" if "spin" not in label else "-", label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("copies E (N = 10 agents each)")
    ax.set_ylabel("team-steps / s (wall)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _jaxmarl_python(given: str | None) -> str | None:
    if given:
        return given
    try:
        import jaxmarl  # noqa: F401
    except ImportError:
        return None
    return sys.executable


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 256, 1024, 4096], help="copies E at N = 10")
    parser.add_argument("--large", type=int, nargs="+", default=[256], help="copies E at N = 100")
    parser.add_argument("--steps", type=int, default=30, help="steps per timed block")
    parser.add_argument("--repeats", type=int, default=3, help="timed blocks per figure (the best is kept)")
    parser.add_argument("--no-vmas", action="store_true", help="skip VMAS")
    parser.add_argument(
        "--vmas-max-pairs",
        type=int,
        default=500_000,
        help="time VMAS only up to this many agent pairs E x N^2 (its collision step is quadratic in N)",
    )
    parser.add_argument("--jaxmarl-python", default=None, help="python of an environment with jaxmarl and jax")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    parser.add_argument("--figure", default=None, help="also plot team-steps/s against E to this PNG file")
    args = parser.parse_args(argv)
    if os.environ.get("OMP_NUM_THREADS") != "1":
        print("note: set OMP_NUM_THREADS=1 so that VMAS runs on one torch thread", file=sys.stderr)
    threads = spin_envs.kernels.available_threads()
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, {os.cpu_count()} cores")
    jax_python = _jaxmarl_python(args.jaxmarl_python)
    if jax_python is None:
        print("# JaxMARL: not installed here (pip install jaxmarl jax, or --jaxmarl-python)")
    jax = time_jaxmarl(jax_python, 10, args.sizes, args.steps, args.repeats) if jax_python else None
    rows: list[dict[str, Any]] = []
    cases = [(e, 10) for e in args.sizes] + [(e, 100) for e in args.large]
    header = (
        f"| E | N | spin, 1 thread | spin, {threads} threads | speed-up | spin sequential, 1 thread "
        "| VMAS | JaxMARL step | JaxMARL scan |"
    )
    print(header)
    print("|" + "---:|" * (header.count("|") - 1))
    for e, n in cases:
        one = time_spin(e, n, "vectorized", args.steps, args.repeats, 1)
        every = time_spin(e, n, "vectorized", args.steps, args.repeats, threads)
        seq = time_spin(e, n, "sequential", args.steps, args.repeats, 1)
        vmas_here = not args.no_vmas and e * n * n <= args.vmas_max_pairs
        vm = time_vmas(e, n, args.steps, args.repeats) if vmas_here else None
        jr = jax["rates"].get(str(e)) if jax and n == 10 else None
        rows.append({"E": e, "N": n, "threads": threads, "one": one, "all": every, "sequential": seq, "vmas": vm,
                     "jaxmarl": jr})  # fmt: skip
        cells = [
            f"{one[0]:,.0f}",
            f"{every[0]:,.0f}",
            f"{every[0] / one[0]:.2f}×",
            f"{seq[0]:,.0f}",
            f"{vm[0]:,.0f}" if vm else "–",
            f"{jr['step']:,.0f}" if jr else "–",
            f"{jr['scan']:,.0f}" if jr else "–",
        ]
        print(f"| {e} | {n} | " + " | ".join(cells) + " |", flush=True)
    print(f"team-steps/s, wall clock; best of {args.repeats} blocks of {args.steps} steps; – : not timed")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "jax": jax and jax["jax"]}, fh, indent=1)
    if args.figure:
        plot(rows, args.figure)


if __name__ == "__main__":
    main()
