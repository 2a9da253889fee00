"""``spin-mappo-train`` (also ``python -m mappo_training``): train, resume and export MAPPO policies.

Examples::

    spin-mappo-train --scenario tracking --frames 600000 --seed 0 --out runs/tracking
    spin-mappo-train --scenario tracking --frames 800000 --out runs/tracking --resume
    spin-mappo-train --scenario coverage --frames 3840 --out /tmp/c --set n_envs=8 --set lr=1e-3
    spin-mappo-train --scenario tracking --frames 600000 --out runs/tracking \\
        --export mappo_training/checkpoints/tracking.pt
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import spin_envs
from mappo_training.config import TrainConfig


def _parse_set(items: list[str]) -> dict[str, Any]:
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or key not in names:
            raise SystemExit(f"--set {item!r} is invalid: expected FIELD=VALUE with FIELD one of {sorted(names)}")
        try:
            out[key] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            out[key] = raw
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="spin-mappo-train",
        description="Train a shared-parameter MAPPO policy on a spin-bench scenario (TorchRL).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("Examples::", 1)[1],
    )
    parser.add_argument(
        "--scenario", required=True, choices=spin_envs.scenario_names(), help="registered scenario short name"
    )
    parser.add_argument(
        "--frames",
        type=int,
        default=TrainConfig.total_frames,
        help="total team frames (default %(default)s); on --resume, the new total",
    )
    parser.add_argument("--seed", type=int, default=0, help="run seed (training episodes use (seed+1)*10^6 + j)")
    parser.add_argument("--out", required=True, type=Path, help="folder for checkpoint.pt and the logs")
    parser.add_argument("--n-agents", type=int, default=TrainConfig.n_agents, help="number of agents N")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    parser.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="override any TrainConfig field (repeatable)"
    )
    parser.add_argument(
        "--export", type=Path, default=None, help="at the end, write the small actor-only policy checkpoint here"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the tqdm progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = TrainConfig(
            scenario=args.scenario,
            total_frames=args.frames,
            seed=args.seed,
            n_agents=args.n_agents,
            **_parse_set(args.set),
        )
    except (TypeError, ValueError) as err:
        print(f"spin-mappo-train: {err}", file=sys.stderr)
        return 2
    # torch is imported only now, so that --help and config errors are instant.
    from mappo_training.checkpoint import CheckpointError, load_checkpoint, policy_payload, save_checkpoint
    from mappo_training.trainer import train

    try:
        summary = train(config, args.out, resume=args.resume, progress=not args.no_progress)
        if args.export is not None:
            payload = load_checkpoint(args.out / "checkpoint.pt")
            save_checkpoint(policy_payload(payload), args.export)
    except CheckpointError as err:
        print(f"spin-mappo-train: {err}", file=sys.stderr)
        return 1
    ev = summary.get("eval") or {}
    print(
        json.dumps(
            {k: summary[k] for k in ("scenario", "iteration", "frames", "wall_s")}
            | {
                k: ev.get(k)
                for k in ("final_mean", "final_std", "initial_mean", "lloyd_final_mean", "lloyd_initial_mean")
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
