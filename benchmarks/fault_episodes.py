"""One MultiGoal episode per fault, side by side with the plain one, into ``docs/figures/faults.png``.

The agents follow a simple rule computed from their own observations only (head for the
nearest goal, step away from peers closer than 6: it reads the peer slots, so a lost link
or a displaced peer changes what it does), from the same seeded start in every panel:

* plain: no fault;
* attrition: the end of a failed agent's path is a cross (it stays there as an obstacle);
* stuck actuators: a stalled agent's path turns grey at its onset (it coasts to a stop);
* byzantine positions: each liar's true end (filled) and where its peers see it (hollow);
* observation delay: the paths with the delay, the plain ones faint beneath;
* link loss: the paths, with the fraction of occupied peer slots lost over the episode.

Usage::

    python benchmarks/fault_episodes.py            # writes docs/figures/faults.png
    python benchmarks/fault_episodes.py --steps 60 --out /tmp/faults.png
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import spin_envs  # noqa: E402
from spin_envs import core, kernels  # noqa: E402
from spin_envs.faults import BYZANTINE_SHIFT  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PANELS: list[tuple[str, dict[str, Any]]] = [
    ("plain", {}),
    ("attrition_rate = 0.5", {"attrition_rate": 0.5}),
    ("stuck_rate = 0.5", {"stuck_rate": 0.5}),
    ("byzantine_rate = 0.5", {"byzantine_rate": 0.5}),
    ("obs_delay = 6", {"obs_delay": 6}),
    ("link_loss = 0.75", {"link_loss": 0.75}),
]


def seek(obs: np.ndarray, layout: dict[str, slice], rng: np.random.Generator) -> np.ndarray:
    """Actions ``(N, 5)`` from the stacked observations ``(N, obs_dim)`` (rows of failed agents are zeros)."""
    n = len(obs)
    targets = obs[:, layout["targets"]].reshape(n, -1, 2)
    goal = targets[np.arange(n), np.argmin((targets**2).sum(-1), axis=1)]
    peers = obs[:, layout["peers"]].reshape(n, -1, 2)
    mask = obs[:, layout["peer_mask"]] > 0.5
    dist = np.linalg.norm(peers, axis=-1)
    close = mask & (dist < 6.0)
    repel = -(peers / np.maximum(dist, 1e-6)[..., None] * close[..., None]).sum(axis=1)
    u = 0.15 * goal + 1.5 * repel + rng.normal(0.0, 0.2, size=(n, 2))
    act = np.zeros((n, 5))
    act[:, 1], act[:, 2] = np.clip(-u[:, 0], 0, 1), np.clip(u[:, 0], 0, 1)  # left, right
    act[:, 3], act[:, 4] = np.clip(-u[:, 1], 0, 1), np.clip(u[:, 1], 0, 1)  # down, up
    return act


def episode(faults: dict[str, Any], steps: int, seed: int) -> dict[str, Any]:
    """One episode of the batched world with ``faults``: paths, targets, draws and lost-link counts."""
    env = spin_envs.make_vec("multi_goal", num_envs=1, max_cycles=steps, **faults)
    obs, _ = env.reset(seed=seed)
    world, rng = env.world, np.random.default_rng(seed)
    layout = world.layout
    paths = [world.positions[0].copy()]
    occupied = lost = 0
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(seek(obs[0], layout, rng)[None])
        if terminated[0] or truncated[0]:
            break
        paths.append(world.positions[0].copy())
        if faults.get("link_loss"):
            # The peers each agent would see without the loss, from the same true state.
            clean = core.observe(world.positions, world.velocities, world.targets, env.config)
            occupied += int(clean[..., layout["peer_mask"]].sum())
            lost += int((clean[..., layout["peer_mask"]] - obs[..., layout["peer_mask"]]).sum())
    fs = world.fault_state
    return {
        "paths": np.stack(paths),
        "targets": world.targets[0].copy(),
        "failed_at": None if fs is None else fs.failed_at[0].copy(),
        "stuck_at": None if fs is None else fs.stuck_at[0].copy(),
        "shift": None if fs is None else fs.shift[0].copy(),
        "lost": lost / occupied if occupied else None,
    }


def draw(steps: int, seed: int, out: Path) -> Path:
    fig, axes = plt.subplots(2, 3, figsize=(11, 7.6))
    plain = episode({}, steps, seed)
    colours = plt.get_cmap("tab10")(np.arange(10))
    for ax, (title, faults) in zip(axes.ravel(), PANELS, strict=True):
        run = plain if not faults else episode(faults, steps, seed)
        paths = run["paths"]
        if "obs_delay" in faults:
            for i in range(paths.shape[1]):
                ax.plot(plain["paths"][:, i, 0], plain["paths"][:, i, 1], color=colours[i], alpha=0.2, lw=1)
        for i in range(paths.shape[1]):
            path = paths[:, i]
            stuck_at = run["stuck_at"]
            onset = len(path) if stuck_at is None or stuck_at[i] == kernels.NEVER else min(int(stuck_at[i]), len(path))
            ax.plot(path[:onset, 0], path[:onset, 1], color=colours[i], lw=1.2)
            if onset < len(path):
                ax.plot(path[onset - 1 :, 0], path[onset - 1 :, 1], color="0.55", lw=1.2)
                ax.plot(*path[onset - 1], "o", color="0.3", ms=3)
            failed = run["failed_at"] is not None and run["failed_at"][i] <= len(path) - 1
            ax.plot(*path[-1], "x" if failed else "o", color="k" if failed else colours[i], ms=6 if failed else 3)
            shift = run["shift"]
            if shift is not None and np.any(shift[i]):
                seen = path[-1] + shift[i]
                ax.plot(*seen, "o", mfc="none", mec="crimson", ms=6)
                ax.annotate("", seen, path[-1], arrowprops={"arrowstyle": "->", "color": "crimson", "lw": 0.8})
        ax.plot(run["targets"][:, 0], run["targets"][:, 1], "*", color="goldenrod", ms=12, mec="k", mew=0.5)
        if run["lost"] is not None:
            title += f" ({100 * run['lost']:.0f}% of links lost)"
        if "byzantine_rate" in faults:
            title += f"\nshift = {BYZANTINE_SHIFT:g} x sense_radius"
        ax.set_title(title, fontsize=9)
        ax.set_xlim(0, 100)
        ax.set_ylim(0, 100)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
    fig.suptitle(f"spin/MultiGoal-v0, N = 10, {steps} steps, seed {seed}: one episode per fault", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=80)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "faults.png")
    args = parser.parse_args(argv)
    print(f"wrote {draw(args.steps, args.seed, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
