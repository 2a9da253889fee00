"""Roll the classical baselines out on the three scenarios and compare with the paper's Table 1.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/baseline_rollouts.py --seeds 20 [--policies apf cbba lloyd]

Each run: ``spin_envs.make(scenario, n_agents=N, reward_mode="zero")``, ``env.reset(seed=s)``,
``policy.reset(s)``, ``max_cycles`` steps, then the env's primary metric on the true final
state (``env.unwrapped.task_metric()``: Tracking mean agent–target distance, Coverage
spatial entropy, MultiGoal mean nearest-goal distance). Prints a Markdown table with the
mean ± population std over seeds, the paper's value and the relative difference.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import spin_envs
import spin_policies

SCENARIOS = ("tracking", "coverage", "multi_goal")
PAPER_NAMES = {"apf": "APF", "cbba": "CBBA", "spin": "SPIN"}
TABLE1 = Path(__file__).resolve().parents[1] / "leaderboard" / "data" / "paper_table1.csv"


def paper_values() -> dict[tuple[str, str], float]:
    """``{(scenario, METHOD): final}`` from the paper's Table 1 (shipped with the leaderboard)."""
    with TABLE1.open() as fh:
        return {(r["scenario"], r["method"]): float(r["final"]) for r in csv.DictReader(fh)}


def rollout(policy_name: str, scenario: str, seed: int, n_agents: int) -> float:
    """Final primary metric of one episode."""
    env = spin_envs.make(scenario, n_agents=n_agents, reward_mode="zero")
    obs, _ = env.reset(seed=seed)
    policy = spin_policies.make(policy_name, env)
    policy.reset(seed)
    while env.agents:
        obs, *_ = env.step(policy.act(obs))
    return env.unwrapped.task_metric()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds 0 … seeds-1")
    parser.add_argument("--n-agents", type=int, default=10)
    parser.add_argument("--policies", nargs="+", default=["apf", "cbba", "cbba_local", "lloyd"])
    args = parser.parse_args()
    paper = paper_values()
    print(f"N = {args.n_agents}, seeds 0..{args.seeds - 1}, reward_mode='zero'\n")
    print("| scenario | policy | ours (mean ± std) | paper | difference |")
    print("|---|---|---|---|---|")
    for scenario in SCENARIOS:
        for name in args.policies:
            start = time.perf_counter()
            values = np.array([rollout(name, scenario, s, args.n_agents) for s in range(args.seeds)])
            ref = paper.get((scenario, PAPER_NAMES.get(name, "")))
            if ref is None or args.n_agents != 10:
                diff = "–"
            elif scenario == "coverage":
                diff = f"{values.mean() - ref:+.3f}"
            else:
                diff = f"{100 * (values.mean() - ref) / ref:+.1f}%"
            ref_s = f"{ref:.3f}" if ref is not None and args.n_agents == 10 else "–"
            print(
                f"| {scenario} | {name} | {values.mean():.3f} ± {values.std():.3f} | {ref_s} | {diff} |"
                f"  <!-- {time.perf_counter() - start:.1f}s -->"
            )


if __name__ == "__main__":
    main()
