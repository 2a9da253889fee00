"""Roll the classical baselines out on every registered scenario and compare with the paper's Table 1.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/baseline_rollouts.py --seeds 20 \\
        [--policies apf cbba] [--dynamics prototype]

Each run: ``spin_envs.make(scenario, n_agents=N, reward_mode="zero")``, ``env.reset(seed=s)``,
``policy.reset(s)``, ``max_cycles`` steps, then the primary metric on the true final state
(``env.unwrapped.task_metric()``: Tracking mean agent–target distance, Coverage spatial
entropy, MultiGoal mean nearest-goal distance). Prints a Markdown table with the mean ±
population std over seeds, the paper's value and the difference, and the policy entropy
(nats, of ``behaviour_distribution()``, mean over agents and steps).

``--dynamics prototype`` isolates the world step (read off
``tests/data/golden_prototype_n10.npz``, see ``docs/baselines.md``): it steps the world with
:func:`prototype_step`, a plain double loop of the prototype's pair-by-pair body exclusion,
instead of ``env.step`` (observations are still built by ``spin_envs.core.build_observations``;
the target path is read from the env's batched world, a benchmark-only use of its internals).
``--check-dynamics`` verifies it and the env's step against every recorded transition of the
golden file. (The env draws the goals and anchors at the prototype's cell centres itself.)

The paper's value is compared as a relative difference for a metric with units (distances)
and as an absolute one for a pure number (Coverage's entropy, quantised in steps of ~0.03).
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import spin_envs
import spin_policies
from spin_envs import core

PAPER_NAMES = {"apf": "APF", "cbba": "CBBA", "spin": "SPIN"}
ROOT = Path(__file__).resolve().parents[1]
TABLE1 = ROOT / "leaderboard" / "data" / "paper_table1.csv"
GOLDEN = ROOT / "tests" / "data" / "golden_prototype_n10.npz"


def paper_values(column: str = "final") -> dict[tuple[str, str], float]:
    """``{(scenario, METHOD): value}`` of a column of the paper's Table 1 (shipped with the leaderboard)."""
    with TABLE1.open() as fh:
        return {(r["scenario"], r["method"]): float(r[column]) for r in csv.DictReader(fh)}


def entropy(p: np.ndarray) -> float:
    """Mean over agents of the Shannon entropy (nats) of the rows of ``p``."""
    return float(-(p * np.log(np.clip(p, 1e-300, None))).sum(axis=1).mean())


def prototype_step(x: np.ndarray, v: np.ndarray, actions: np.ndarray, cfg: spin_envs.WorldConfig, tol: float = 1e-6):
    """The prototype's world step (docs/envs.md, "Body exclusion and its tolerance"), its exclusion pair by pair in index order.

    Each sweep visits the pairs ``i < j`` in order; a pair closer than ``2r − tol`` is pushed
    apart by half the penetration each, both velocities × 0.6, both clamped into the arena;
    up to 3 sweeps, stopping after a sweep without a push. The tolerance stands for the
    prototype's rounding: without it a just-separated pair (distance 4 − 1e-15) is pushed
    again and its velocities damped twice, which the recorded traces do not show.
    A plain double loop (a reference, N = 10).
    """
    accel = np.stack([actions[:, 2] - actions[:, 1], actions[:, 4] - actions[:, 3]], axis=1)  # [hold, l, r, d, u]
    v = cfg.velocity_retention * v + cfg.accel_gain * accel
    speed = np.linalg.norm(v, axis=1)
    fast = speed > cfg.max_speed
    v[fast] *= (cfg.max_speed / speed[fast])[:, None]
    x = x + v
    hit = (x < 0.0) | (x > cfg.arena_size)  # a wall clamps the position and damps that axis
    x = np.clip(x, 0.0, cfg.arena_size)
    v = np.where(hit, v * cfg.wall_bounce, v)
    gap = cfg.min_distance
    for _ in range(cfg.exclusion_sweeps):
        pushed = False
        for i in range(len(x)):
            for j in range(i + 1, len(x)):
                diff = x[i] - x[j]
                dist = float(np.linalg.norm(diff))
                if 1e-9 < dist < gap - tol:
                    push = 0.5 * (gap - dist) * diff / dist
                    x[i] += push
                    x[j] -= push
                    v[[i, j]] *= cfg.push_velocity_factor
                    x[i] = np.clip(x[i], 0.0, cfg.arena_size)
                    x[j] = np.clip(x[j], 0.0, cfg.arena_size)
                    pushed = True
        if not pushed:
            break
    return x, v


def check_dynamics() -> None:
    """Step every recorded golden state with its recorded action through both world steps."""
    cfg = spin_envs.CoverageConfig()
    with np.load(GOLDEN) as data:
        keys = sorted(k[: -len("_positions")] for k in data.files if k.endswith("_positions"))
        worst = {"env": [0.0, 0], "prototype": [0.0, 0]}
        total = 0
        for key in keys:
            pos, vel, act = data[f"{key}_positions"], data[f"{key}_velocities"], data[f"{key}_actions"]
            for t in range(len(act)):
                total += 1
                for name, step in (("env", core.step_dynamics), ("prototype", prototype_step)):
                    x, v = step(pos[t].copy(), vel[t].copy(), act[t], cfg)
                    err = max(np.abs(x - pos[t + 1]).max(), np.abs(v - vel[t + 1]).max())
                    worst[name][0] = max(worst[name][0], err)
                    worst[name][1] += err > 1e-5
    for name, (err, bad) in worst.items():
        print(f"{name:>9} dynamics: {bad} of {total} recorded transitions off by > 1e-5 (max {err:.2e})")


def rollout(policy_name: str, scenario: str, seed: int, n_agents: int, dynamics: str = "env") -> tuple[float, float]:
    """Final primary metric of one episode and its policy entropy averaged over steps."""
    env = spin_envs.make(scenario, n_agents=n_agents, reward_mode="zero")
    obs, _ = env.reset(seed=seed)
    policy = spin_policies.make(policy_name, env)
    policy.reset(seed)
    entropies = []
    if dynamics == "env":
        while env.agents:
            obs, *_ = env.step(policy.act(obs))
            entropies.append(entropy(policy.behaviour_distribution()))
        return env.unwrapped.task_metric(), float(np.mean(entropies))
    base, cfg = env.unwrapped, env.unwrapped.config
    task = base.world.task  # the one copy's task, stacked (E = 1)

    def targets_at(t: int) -> np.ndarray:
        return base.scenario.targets_at(task, np.array([t]), cfg)[0]

    x, v = base.positions, base.velocities
    for t in range(cfg.max_cycles):
        o = core.build_observations(x, v, targets_at(t), cfg)
        x, v = prototype_step(x, v, policy.act_array(o), cfg)
        entropies.append(entropy(policy.behaviour_distribution()))
    final = targets_at(cfg.max_cycles)
    return float(base.scenario.task_metric(x[None], final[None], cfg)[0]), float(np.mean(entropies))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds 0 … seeds-1")
    parser.add_argument("--n-agents", type=int, default=10)
    parser.add_argument("--policies", nargs="+", default=["apf", "cbba", "cbba_local", "lloyd"])
    parser.add_argument("--dynamics", choices=["env", "prototype"], default="env", help="world step")
    parser.add_argument("--check-dynamics", action="store_true", help="check both steps on the golden traces")
    args = parser.parse_args()
    if args.check_dynamics:
        check_dynamics()
        return
    paper, paper_entropy = paper_values(), paper_values("policy_entropy")
    at_paper_n = args.n_agents == 10
    print(f"N = {args.n_agents}, seeds 0..{args.seeds - 1}, dynamics={args.dynamics}\n")
    print("| scenario | policy | ours (mean ± std) | paper | difference | policy entropy (paper) |")
    print("|---|---|---|---|---|---|")
    for scenario in spin_envs.scenario_names():
        absolute = not spin_envs.get_scenario(scenario).metric.units  # a pure number: absolute difference
        for name in args.policies:
            start = time.perf_counter()
            runs = np.array([rollout(name, scenario, s, args.n_agents, args.dynamics) for s in range(args.seeds)])
            values, ent = runs[:, 0], runs[:, 1].mean()
            ref = paper.get((scenario, PAPER_NAMES.get(name, ""))) if at_paper_n else None
            ref_ent = paper_entropy.get((scenario, PAPER_NAMES.get(name, ""))) if at_paper_n else None
            if ref is None:
                ref_s, diff = "–", "–"
            elif absolute:
                ref_s, diff = f"{ref:.3f}", f"{values.mean() - ref:+.3f}"
            else:
                ref_s, diff = f"{ref:.3f}", f"{100 * (values.mean() - ref) / ref:+.1f}%"
            ent_s = f"{ent:.3f}" + (f" ({ref_ent:.3f})" if ref_ent is not None else "")
            print(
                f"| {scenario} | {name} | {values.mean():.3f} ± {values.std():.3f} | {ref_s} | {diff} | {ent_s} |"
                f"  <!-- {time.perf_counter() - start:.1f}s -->"
            )


if __name__ == "__main__":
    main()
