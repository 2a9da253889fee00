"""Env step time of spin_envs against mpe2's ``simple_spread`` (``_v4`` in mpe2 1.2, else ``_v3``).

Times one env step, observations included, under uniform random actions, through
the batched ``step_arrays`` path and through the PettingZoo dict ``step``, for
``N`` agents at the paper's density (``arena_size = 100·sqrt(N/10)``, 10 agents per
100²) and at a 10× denser "crowded" one (``arena_size = 100·sqrt(N/100)``), and
mpe2 ``simple_spread_v4.parallel_env(N=..., continuous_actions=True)`` at N = 10
and 100 in the same run. Actions (and their dicts) are drawn before the clock
starts, resets happen off the clock, and each figure is the best block mean of
``--repeats`` blocks (the least disturbed by other load on a shared machine), as wall
clock and as process CPU time (which other processes on the machine inflate less).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/env_step.py
    OMP_NUM_THREADS=1 python benchmarks/env_step.py --sizes 10 100 --scenario spin/Coverage-v0
    OMP_NUM_THREADS=1 python benchmarks/env_step.py --overlap   # body-exclusion tolerance table

``--overlap`` measures instead how far the body exclusion (up to 3 vectorised Jacobi
sweeps) leaves agents inside each other: the smallest centre distance after one step
from a valid state (every pair ≥ 4 apart, speeds ≤ 2.6) under uniform random actions
and under an "inward rush" (every agent at full speed and acceleration towards the
arena centre), and over whole 120-step episodes under uniform random actions and
under a "goal rush" (every agent at full acceleration towards its nearest target, in the
first registered scenario whose targets are goals, MultiGoal: the swarm piles onto a few
points), then the goal-rush figure again for more sweeps (``exclusion_sweeps=``).

Targets on a 2-core CPU: N = 10,000 under 30 ms per step (``step_arrays`` at the paper's
density, and the PettingZoo dict ``step`` in the crowded 1,000 × 1,000 arena), at least
100× faster than mpe2 at N = 100, and growth from N = 1,000 to 10,000 no worse than N^1.2.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

import spin_envs

DENSITIES = {
    "paper": lambda n: 100.0 * math.sqrt(n / 10),
    "crowded": lambda n: 100.0 * math.sqrt(n / 100),
}


@dataclass
class Timing:
    """Best block mean of one configuration, in ms per step: wall clock and process CPU time."""

    wall: float
    cpu: float

    def __str__(self) -> str:
        return f"{self.wall:.3f} ({self.cpu:.3f})"


@dataclass
class Row:
    """One timed configuration."""

    n_agents: int
    density: str
    arena_size: float
    arrays: Timing | None = None
    dicts: Timing | None = None


def block_steps(n_agents: int, budget_s: float, guess_ms: float) -> int:
    """Steps per timed block so that one block lasts about ``budget_s``."""
    return int(min(600, max(10, budget_s * 1e3 / guess_ms)))


def time_blocks(
    step: Callable[[int], Any], reset: Callable[[], None], needs_reset: Callable[[], bool], steps: int, repeats: int
) -> Timing:
    """Best mean ms per step over ``repeats`` blocks of ``steps`` steps; resets are off the clock."""
    best = Timing(math.inf, math.inf)
    for _ in range(repeats):
        wall = cpu = 0.0
        done = 0
        while done < steps:
            if needs_reset():
                reset()
            start, start_cpu = time.perf_counter(), time.process_time()
            while done < steps and not needs_reset():
                step(done)
                done += 1
            wall += time.perf_counter() - start
            cpu += time.process_time() - start_cpu
        best = Timing(min(best.wall, wall / steps * 1e3), min(best.cpu, cpu / steps * 1e3))
    return best


def time_spin(
    env_id: str,
    n: int,
    arena: float,
    repeats: int,
    budget_s: float,
    rng: np.random.Generator,
    exclusion: str = "sequential",
) -> Row:
    env = spin_envs.make(env_id, n_agents=n, arena_size=arena, exclusion=exclusion).unwrapped
    row = Row(n, "", arena)
    env.reset(seed=0)
    env.step_arrays(rng.random((n, 5)))  # warm-up: imports, first allocations
    guess = max(0.02, 0.003 * n)
    steps = block_steps(n, budget_s, guess)
    actions = rng.random((steps, n, 5))

    def reset() -> None:
        env.reset(seed=int(rng.integers(1 << 30)))

    row.arrays = time_blocks(lambda t: env.step_arrays(actions[t]), reset, lambda: env._needs_reset, steps, repeats)
    agents = env.possible_agents
    dicts = [dict(zip(agents, actions[t].astype(np.float32), strict=True)) for t in range(steps)]
    reset()
    row.dicts = time_blocks(lambda t: env.step(dicts[t]), reset, lambda: not env.agents, steps, repeats)
    env.close()
    return row


def mpe2_spread() -> Any:
    """mpe2's ``simple_spread`` module: ``simple_spread_v4`` (mpe2 1.2) or ``simple_spread_v3`` (earlier); None without mpe2."""
    import importlib

    for name in ("mpe2.simple_spread_v4", "mpe2.simple_spread_v3"):
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    return None


def time_mpe2(n: int, repeats: int, budget_s: float, rng: np.random.Generator) -> Timing | None:
    spread = mpe2_spread()
    if spread is None:
        return None
    env = spread.parallel_env(N=n, continuous_actions=True, max_cycles=120)
    env.reset(seed=0)
    agents = env.possible_agents
    guess = 0.3 * n if n <= 10 else 0.03 * n * n
    steps = block_steps(n, budget_s, guess)
    dicts = [{a: rng.random(5).astype(np.float32) for a in agents} for _ in range(steps)]
    env.step(dicts[0])

    def reset() -> None:
        env.reset(seed=int(rng.integers(1 << 30)))

    ms = time_blocks(lambda t: env.step(dicts[t]), reset, lambda: not env.agents, steps, repeats)
    env.close()
    return ms


def inward(positions: np.ndarray, side: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities at top speed and saturated actions, both towards the arena centre."""
    direction = side / 2 - positions
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
    return 2.6 * direction, accelerate(direction)


def accelerate(direction: np.ndarray) -> np.ndarray:
    """Actions ``[hold, left, right, down, up]`` that push along ``direction``, saturated."""
    a = np.zeros((len(direction), 5))
    a[:, 2], a[:, 1] = direction[:, 0].clip(0), (-direction[:, 0]).clip(0)
    a[:, 4], a[:, 3] = direction[:, 1].clip(0), (-direction[:, 1]).clip(0)
    return np.clip(10.0 * a, 0.0, 1.0)


def min_distance(positions: np.ndarray) -> float:
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(positions).query(positions, k=2)
    return float(dist[:, 1].min())


def overlap_table(sizes: list[int], trials: int, seeds: int) -> None:
    """Print the smallest centre distance reached in each regime (see the module docstring)."""
    from spin_envs import core

    rng = np.random.default_rng(0)
    print(
        "| N | density | one step, random actions | one step, inward rush | episodes, random actions | episodes, goal rush |"
    )
    print("|---:|---|---:|---:|---:|---:|")
    for n in sizes:
        for density, side_of in DENSITIES.items():
            side = side_of(n)
            cfg = spin_envs.WorldConfig(n_agents=n, arena_size=side)
            worst = {"random": np.inf, "inward": np.inf}
            for _ in range(max(3, trials // max(1, n // 10))):
                x = core.sample_start(rng, cfg)
                speed, angle = rng.uniform(0, 2.6, n), rng.uniform(0, 2 * np.pi, n)
                v = np.stack([speed * np.cos(angle), speed * np.sin(angle)], axis=1)
                worst["random"] = min(
                    worst["random"], min_distance(core.step_dynamics(x, v, rng.random((n, 5)), cfg)[0])
                )
                v_in, a_in = inward(x, side)
                worst["inward"] = min(worst["inward"], min_distance(core.step_dynamics(x, v_in, a_in, cfg)[0]))
            episodes = {"random": np.inf, "rush": np.inf}
            for policy in episodes:
                env = spin_envs.make(goal_scenario(), n_agents=n, arena_size=side).unwrapped
                for seed in range(seeds):
                    obs = env.reset_arrays(seed=seed)
                    truncated = False
                    while not truncated:
                        if policy == "random":
                            act = rng.random((n, 5))
                        else:
                            rel = obs[:, env.layout["targets"]].reshape(n, -1, 2)
                            act = accelerate(rel[np.arange(n), np.argmin((rel**2).sum(-1), axis=1)])
                        obs, _, truncated = env.step_arrays(act)
                        episodes[policy] = min(episodes[policy], min_distance(env.positions))
            print(
                f"| {n:,} | {density} | {worst['random']:.3f} | {worst['inward']:.3f} | "
                f"{episodes['random']:.3f} | {episodes['rush']:.3f} |",
                flush=True,
            )


def goal_scenario() -> str:
    """Id of the first registered scenario whose targets are goals to split over (MultiGoal)."""
    names = [s for s in spin_envs.scenario_names() if spin_envs.get_scenario(s).target_kind == "goal"]
    if not names:
        raise ValueError(f"no registered scenario has target_kind='goal': {spin_envs.scenario_names()}")
    return spin_envs.resolve_id(names[0])


def sweeps_table(sizes: list[int], sweeps: list[int], seeds: int) -> None:
    """Smallest centre distance over goal-rush episodes as the number of exclusion sweeps grows."""
    print("| N | density | " + " | ".join(f"{s} sweeps" for s in sweeps) + " |")
    print("|---:|---|" + "---:|" * len(sweeps))
    for n in sizes:
        for density, side_of in DENSITIES.items():
            cells = []
            for count in sweeps:
                env = spin_envs.make(goal_scenario(), n_agents=n, arena_size=side_of(n), exclusion_sweeps=count)
                env = env.unwrapped
                worst = np.inf
                for seed in range(seeds):
                    obs, truncated = env.reset_arrays(seed=seed), False
                    while not truncated:
                        rel = obs[:, env.layout["targets"]].reshape(n, -1, 2)
                        obs, _, truncated = env.step_arrays(
                            accelerate(rel[np.arange(n), np.argmin((rel**2).sum(-1), axis=1)])
                        )
                        worst = min(worst, min_distance(env.positions))
                cells.append(f"{worst:.3f}")
            print(f"| {n:,} | {density} | " + " | ".join(cells) + " |", flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--scenario",
        default=spin_envs.resolve_id(spin_envs.scenario_names()[0]),
        help="spin_envs id (default: the first registered, %(default)s)",
    )
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000], help="swarm sizes N (default: %(default)s)"
    )
    parser.add_argument(
        "--mpe2-sizes", type=int, nargs="*", default=[10, 100], help="N of the mpe2 anchor runs (default: %(default)s)"
    )
    parser.add_argument("--repeats", type=int, default=5, help="timed blocks per configuration")
    parser.add_argument("--block-seconds", type=float, default=0.4, help="target length of one timed block")
    parser.add_argument(
        "--exclusion",
        default="sequential",
        choices=["sequential", "vectorized"],
        help="body exclusion of the timed envs (default: %(default)s, the prototype's pair order)",
    )
    parser.add_argument("--overlap", action="store_true", help="print the body-exclusion tolerance table instead")
    parser.add_argument(
        "--trials", type=int, default=2000, help="--overlap: one-step trials at N = 10 (fewer for larger N)"
    )
    parser.add_argument("--seeds", type=int, default=5, help="--overlap: episodes per policy")
    parser.add_argument(
        "--sweeps", type=int, nargs="*", default=[3, 10, 30, 100], help="--overlap: sweep counts to compare"
    )
    args = parser.parse_args(argv)
    if args.overlap:
        overlap_table([n for n in args.sizes if n <= 1000], args.trials, args.seeds)
        if args.sweeps:
            print()
            sweeps_table([n for n in args.sizes if n <= 100], args.sweeps, args.seeds)
        return
    rng = np.random.default_rng(0)

    print(
        f"# spin_envs {spin_envs.__version__}, {args.scenario}; numpy {np.__version__}; python {platform.python_version()}; "
        f"{os.cpu_count()} CPUs; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; "
        f"load average {os.getloadavg()[0]:.1f} at start"
    )
    rows: list[Row] = []
    for n in args.sizes:
        for density, side in DENSITIES.items():
            row = time_spin(args.scenario, n, side(n), args.repeats, args.block_seconds, rng, args.exclusion)
            row.density = density
            rows.append(row)
    mpe2 = {n: time_mpe2(n, max(3, args.repeats // 2), 2 * args.block_seconds, rng) for n in args.mpe2_sizes}

    print()
    print("ms per step, wall clock (process CPU time in brackets), best of the timed blocks")
    print()
    print(
        "| N | density | arena side | `step_arrays` | dict `step` | mpe2 `simple_spread` | speed-up vs mpe2, wall (arrays / dict) |"
    )
    print("|---:|---|---:|---:|---:|---:|---:|")
    for row in rows:
        ref = mpe2.get(row.n_agents) if row.density == "paper" else None
        speed = "–" if ref is None else f"{ref.wall / row.arrays.wall:.0f}× / {ref.wall / row.dicts.wall:.0f}×"
        print(
            f"| {row.n_agents:,} | {row.density} | {row.arena_size:.0f} | {row.arrays} | {row.dicts} | "
            f"{'–' if ref is None else ref} | {speed} |"
        )
    print()
    by = {(r.n_agents, r.density): r for r in rows}
    for density in DENSITIES:
        if (1000, density) in by and (10000, density) in by:
            lo, hi = by[1000, density], by[10000, density]
            print(
                f"growth N = 1,000 → 10,000 ({density}), wall (CPU): arrays "
                f"N^{math.log10(hi.arrays.wall / lo.arrays.wall):.2f} (N^{math.log10(hi.arrays.cpu / lo.arrays.cpu):.2f}), "
                f"dict N^{math.log10(hi.dicts.wall / lo.dicts.wall):.2f} (N^{math.log10(hi.dicts.cpu / lo.dicts.cpu):.2f})"
            )
    checks = []
    if (10000, "paper") in by:
        r = by[10000, "paper"]
        checks.append(("N = 10,000 step ≤ 30 ms (paper density, step_arrays, wall)", r.arrays.wall <= 30.0))
    if (10000, "crowded") in by:
        r = by[10000, "crowded"]
        checks.append(("N = 10,000 dict step ≤ 30 ms (crowded, arena 1,000, wall)", r.dicts.wall <= 30.0))
    if (100, "paper") in by and mpe2.get(100):
        checks.append(
            (
                "≥ 100× faster than mpe2 at N = 100 (dict step, wall)",
                mpe2[100].wall / by[100, "paper"].dicts.wall >= 100,
            )
        )
    if (1000, "paper") in by and (10000, "paper") in by:
        exponent = math.log10(by[10000, "paper"].arrays.wall / by[1000, "paper"].arrays.wall)
        checks.append(("growth 1k → 10k ≤ N^1.2 (paper density, step_arrays, wall)", exponent <= 1.2))
    for name, ok in checks:
        print(f"{'PASS' if ok else 'MISS'}  {name}")
    print(f"# load average {os.getloadavg()[0]:.1f} at end")


if __name__ == "__main__":
    main()
