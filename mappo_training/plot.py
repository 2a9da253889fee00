"""Training curves from a run's ``train_log.csv`` and ``eval_log.csv``.

Usage::

    python -m mappo_training.plot runs/tracking runs/coverage runs/multi_goal --out docs

writes ``docs/mappo_<scenario>.png`` per run: the mean training episode return (team
reward summed over 120 steps) and the deterministic evaluation's final task metric
(and, for a coverage task such as Coverage, the Lloyd coverage cost) against team frames.
Labels come from the run's scenario (``spin_envs.get_scenario``).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import spin_envs
from spin_envs.scenarios.base import Scenario


def _read(path: Path) -> dict[str, list[float]]:
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: [float(r[k]) for r in rows] for k in (rows[0] if rows else {})}


def _seed_label(summary: dict) -> str:
    seeds = sorted(summary["config"].get("eval_seeds") or (100, 101, 102, 103, 104))
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"seeds {seeds[0]}–{seeds[-1]}"
    return "seeds " + ", ".join(map(str, seeds))


def plot_run(run_dir: str | Path, out_dir: str | Path) -> Path:
    """Write ``mappo_<scenario>.png`` for one run folder; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    scenario = summary["scenario"]
    task = spin_envs.get_scenario(scenario)
    coverage_task = task.target_kind == "anchor"  # the Lloyd cost is its smooth score
    train, ev = _read(run_dir / "train_log.csv"), _read(run_dir / "eval_log.csv")
    for log in (train, ev):
        log["frames"] = [f / 1000 for f in log["frames"]]
    # The default credit averages to the team reward; a scenario's own credit (Coverage's
    # difference reward) does not, so its return is labelled as such.
    own_credit = type(task).agent_credit is not Scenario.agent_credit
    credit = summary["config"].get("agent_credit", False) and own_credit
    ret_label = "training return (per-agent credit)" if credit else "training episode return"
    panels = 3 if coverage_task else 2
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 3.4), constrained_layout=True)
    axes[0].plot(train["frames"], train["episode_return"], lw=1)
    axes[0].set(xlabel="team frames (thousands)", ylabel=ret_label, title=f"{scenario}: return")
    axes[1].errorbar(ev["frames"], ev["final_mean"], yerr=ev["final_std"], lw=1, capsize=2)
    axes[1].axhline(ev["initial_mean"][0], ls="--", c="grey", lw=1, label="initial state")
    axes[1].set(
        xlabel="team frames (thousands)",
        ylabel=f"final {task.metric.description} {task.metric.arrow}",
        title=f"eval (deterministic, {_seed_label(summary)})",
    )
    if coverage_task:
        axes[2].errorbar(ev["frames"], ev["lloyd_final_mean"], yerr=ev["lloyd_final_std"], lw=1, capsize=2)
        axes[2].axhline(ev["lloyd_initial_mean"][0], ls="--", c="grey", lw=1, label="initial state")
        axes[2].set(xlabel="team frames (thousands)", ylabel="final Lloyd cost H ↓", title="Lloyd coverage cost")
        axes[2].legend()
    axes[1].legend()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"mappo_{scenario}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Plot MAPPO training curves.")
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (with train_log.csv, eval_log.csv)")
    parser.add_argument("--out", type=Path, default=Path("docs"))
    args = parser.parse_args(argv)
    for run in args.runs:
        print(plot_run(run, args.out))


if __name__ == "__main__":
    main()
