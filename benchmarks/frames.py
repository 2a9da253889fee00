"""Render one ``rgb_array`` frame of each scenario mid-episode into ``docs/frames/``.

Agents follow a simple goal-seeking rule computed from their own observations only
(head for the nearest target, or, where the targets are anchors of a coverage task, for
the anchor given by the agent index, and step away from peers closer than 6), with a little seeded noise, for
``--step`` steps from ``reset(seed=--seed)``.

Usage::

    python benchmarks/frames.py            # writes docs/frames/{tracking,coverage,multi_goal}.png
    python benchmarks/frames.py --step 30 --out /tmp/frames
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image

import spin_envs

ROOT = Path(__file__).resolve().parents[1]


def seek(obs: np.ndarray, env: spin_envs.SwarmEnv, rng: np.random.Generator) -> np.ndarray:
    """Goal-seeking actions ``(N, 5)`` from the stacked observations ``(N, obs_dim)``."""
    n, layout = len(obs), env.layout
    targets = obs[:, layout["targets"]].reshape(n, -1, 2)
    if env.scenario.target_kind == "anchor":
        goal = targets[np.arange(n), np.arange(n) % targets.shape[1]]
    else:
        goal = targets[np.arange(n), np.argmin((targets**2).sum(-1), axis=1)]
    peers = obs[:, layout["peers"]].reshape(n, -1, 2)
    mask = obs[:, layout["peer_mask"]] > 0.5
    dist = np.linalg.norm(peers, axis=-1)
    close = mask & (dist < 6.0)
    repel = -(peers / np.maximum(dist, 1e-6)[..., None] * close[..., None]).sum(axis=1)
    u = 0.15 * goal + 1.5 * repel + rng.normal(0.0, 0.3, size=(n, 2))
    act = np.zeros((n, 5), np.float32)
    act[:, 2], act[:, 1] = u[:, 0].clip(0), (-u[:, 0]).clip(0)
    act[:, 4], act[:, 3] = u[:, 1].clip(0), (-u[:, 1]).clip(0)
    return np.clip(act, 0.0, 1.0)


def render_frame(env_id: str, step: int, seed: int, n_agents: int) -> np.ndarray:
    env = spin_envs.make(env_id, n_agents=n_agents, render_mode="rgb_array").unwrapped
    obs = env.reset_arrays(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(step):
        obs, _, _ = env.step_arrays(seek(obs, env, rng))
    frame = env.render()
    env.close()
    return frame


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--step", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-agents", type=int, default=10)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "frames")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for env_id, entry in spin_envs.REGISTRY.items():
        frame = render_frame(env_id, args.step, args.seed, args.n_agents)
        path = args.out / f"{entry.env_cls.scenario.name}.png"
        Image.fromarray(frame).save(path, optimize=True)
        print(f"{env_id}: {frame.shape} -> {path}")


if __name__ == "__main__":
    main()
