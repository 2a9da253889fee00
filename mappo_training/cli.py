"""``spin-mappo-train`` (also ``python -m mappo_training``): train, resume and export MAPPO policies.

Examples::

    spin-mappo-train --scenario tracking --frames 600000 --seed 0 --out runs/tracking
    spin-mappo-train --scenario tracking --frames 800000 --out runs/tracking --resume
    spin-mappo-train --scenario coverage --frames 3840 --out /tmp/c --set n_envs=8 --set lr=1e-3
    spin-mappo-train --scenario tracking --frames 96000 --snapshots 4 --out runs/tracking_budget
    spin-mappo-train --scenario tracking --frames 600000 --device auto --out runs/tracking_gpu
    spin-mappo-train --scenario tracking --frames 600000 --out runs/tracking \\
        --export mappo_training/checkpoints/tracking.pt
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib
import json
import os
import sys
from pathlib import Path
from typing import Any

import spin_envs
from mappo_training.config import DEVICES, TrainConfig
from spin_envs.config import did_you_mean, unknown_name


def _scenario(text: str) -> str:
    """The short name of a registered scenario named by its short name, its id, or ``module:id``.

    ``module:id`` imports ``module`` first (the current directory is on ``sys.path`` for it),
    which registers the scenario with :func:`spin_envs.register`, as the leaderboard does.
    """
    module, sep, name = text.partition(":")
    if sep:
        if os.getcwd() not in sys.path:
            sys.path.insert(0, os.getcwd())
        try:
            importlib.import_module(module)
        except (ImportError, ValueError) as err:  # ValueError: an empty module name
            raise argparse.ArgumentTypeError(f"cannot import module {module!r} ({err})") from None
    else:
        name = text
    try:
        return spin_envs.get_scenario(name).name
    except (KeyError, ValueError, TypeError):
        raise argparse.ArgumentTypeError(
            f"unknown scenario {name!r}: expected one of {spin_envs.scenario_names()}, a registered id "
            f"{sorted(spin_envs.REGISTRY)} or module:id."
            + did_you_mean(name, [*spin_envs.scenario_names(), *spin_envs.REGISTRY])
        ) from None


def _parse_set(items: list[str]) -> dict[str, Any]:
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or key not in names:
            raise ValueError(f"--set {item!r} is invalid: expected FIELD=VALUE with FIELD one of {sorted(names)}")
        try:
            out[key] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            out[key] = raw
    return out


def _parse_range(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    low, sep, high = text.partition(":")
    try:
        pair = (int(low), int(high)) if sep else None
    except ValueError:
        pair = None
    if pair is None or not 1 <= pair[0] <= pair[1]:
        raise ValueError(f"--validated-n {text!r} is invalid: expected LOW:HIGH with integers 1 <= LOW <= HIGH")
    return pair


def _env_threads(text: str) -> int:
    """``--env-threads``: an integer in ``[1, NUMBA_NUM_THREADS]``."""
    from spin_envs.kernels import available_threads

    most = available_threads()
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= most:
        raise argparse.ArgumentTypeError(
            f"expected an integer in [1, {most}] (NUMBA_NUM_THREADS caps it), got {text!r}"
        )
    return value


def _device(text: str) -> str:
    """``--device``: one of :data:`~mappo_training.config.DEVICES` (whether this machine has a GPU is checked later)."""
    if text not in DEVICES:
        raise argparse.ArgumentTypeError(unknown_name("device", text, DEVICES))
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="spin-mappo-train",
        description="Train a shared-parameter MAPPO policy on a spin-bench scenario (TorchRL).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("Examples::", 1)[1],
    )
    parser.add_argument(
        "--scenario",
        required=True,
        type=_scenario,
        metavar="SCENARIO",
        help=f"a registered scenario: a short name ({', '.join(spin_envs.scenario_names())}), an id "
        "(spin/Tracking-v0) or module:id for one registered by a module of yours on import",
    )
    parser.add_argument(
        "--frames",
        type=int,
        default=None,
        help=f"total team frames (default {TrainConfig.total_frames}); on --resume, the new total (default: the "
        "run's own), never below what is done",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=None,
        help="run seed (default 0; training episodes use (seed+1)*10^6 + j); --resume refuses another one",
    )
    parser.add_argument(
        "--out",
        required=True,
        type=Path,
        help="folder for checkpoint.pt and the logs: new or empty, unless --resume continues the run in it",
    )
    parser.add_argument(
        "--n-agents",
        type=int,
        default=None,
        help=f"number of agents N (default {TrainConfig.n_agents}); --resume refuses another one",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in OUT from OUT/checkpoint.pt; only --frames and --device may differ from the run's config",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override any TrainConfig field (repeatable); with --resume, only values equal to the run's",
    )
    parser.add_argument(
        "--export", type=Path, default=None, help="at the end, write the small actor-only policy checkpoint here"
    )
    parser.add_argument(
        "--validated-n",
        default=None,
        metavar="LOW:HIGH",
        help="with --export: the swarm sizes the policy was scored on, recorded in the file; outside them "
        "MappoPolicy warns (default: the training N only)",
    )
    parser.add_argument(
        "--snapshots",
        type=int,
        default=None,
        metavar="K",
        help="keep K policy-only snapshots along the run, at the iterations closest to k/K of the budget, in "
        "OUT/snapshots/frames_{frames:09d}.pt (default 0: none)",
    )
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="where to collect: local (this process) or ray (Ray workers, each stepping n_envs / workers copies, "
        "TorchRL's RayCollector; docs/mappo.md) (default: local)",
    )
    parser.add_argument(
        "--workers", type=int, default=2, help="with --backend ray: Ray workers; must divide n_envs (default: 2)"
    )
    parser.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="with --backend ray: a running Ray cluster's address (default: start a local Ray instance)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        metavar="T",
        help="torch threads of this process (default: 1; small networks train fastest on one)",
    )
    parser.add_argument(
        "--device",
        type=_device,
        default=None,
        metavar="{" + ",".join(DEVICES) + "}",
        help="where the learner's networks and batches live: cpu, cuda, or auto (cuda when torch sees a GPU); the "
        "envs step on the CPU either way. Recorded in the checkpoint and summary.json; --resume may change it "
        f"(default {TrainConfig.device})",
    )
    parser.add_argument(
        "--env-threads",
        type=_env_threads,
        default=None,
        metavar="T",
        help="threads of the collection env's compiled kernels (default: auto, every core from 8192 agent-copies "
        "E x N on, else 1); the batches are the same for any number",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the tqdm progress bar")
    return parser


def _unrecognized(parser: argparse.ArgumentParser, extras: list[str]) -> str:
    """The usage error for leftover arguments: the first unknown option, the options and the closest one."""
    # argparse has no public list of a parser's options; its actions are the documented way in.
    options = [s for action in parser._actions for s in action.option_strings if s.startswith("--")]
    unknown = [e.partition("=")[0] for e in extras if e.startswith("-") and e != "-"]
    if not unknown:
        return f"unrecognized arguments: {' '.join(extras)}"
    return unknown_name("option", unknown[0], options)


def _report(summary: dict[str, Any]) -> str:
    ev = summary.get("eval") or {}
    fields = ("final_mean", "final_std", "initial_mean", "lloyd_final_mean", "lloyd_initial_mean")
    return json.dumps(
        {k: summary[k] for k in ("scenario", "device", "iteration", "frames", "wall_s")}
        | {k: ev.get(k) for k in fields}
    )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``spin-mappo-train``.

    Returns:
        0 when the run trained (or was already complete); 1 when a checkpoint cannot be read or
        written; 2 for bad arguments, a config error, a non-empty ``--out`` without ``--resume``,
        or a ``--resume`` that would change the run.
    """
    parser = build_parser()
    args, extras = parser.parse_known_args(argv)
    if extras:
        parser.error(_unrecognized(parser, extras))  # exits with status 2
    try:
        overrides = _parse_set(args.set)
        validated_n = _parse_range(args.validated_n)
    except ValueError as err:
        parser.error(str(err))  # exits with status 2
    given = {
        "total_frames": args.frames,
        "seed": args.seed,
        "n_agents": args.n_agents,
        "snapshots": args.snapshots,
        "device": args.device,
    }
    given = {k: v for k, v in given.items() if v is not None} | overrides
    fields: dict[str, Any] = {"scenario": args.scenario}
    if args.resume:  # the run's own config, with what was given on top; train() refuses any change
        from mappo_training.checkpoint import CheckpointError, load_checkpoint

        try:
            fields = {**load_checkpoint(args.out / "checkpoint.pt")["config"], **fields}
        except CheckpointError as err:
            print(f"spin-mappo-train: {err}", file=sys.stderr)
            return 1
    try:
        if args.resume:
            config = TrainConfig.from_dict({**fields, **given})
        else:  # a new run starts from the scenario's defaults
            config = TrainConfig.for_scenario(args.scenario, **given)
    except (TypeError, ValueError) as err:
        print(f"spin-mappo-train: {err}", file=sys.stderr)
        return 2
    from mappo_training.distributed import check_backend

    try:
        check_backend(args.backend, args.workers, config.n_envs)
    except ValueError as err:
        print(f"spin-mappo-train: {err}", file=sys.stderr)
        return 2
    # torch is imported only now for a new run, so that --help and config errors are instant.
    import torch

    from mappo_training.checkpoint import CheckpointError, load_checkpoint, policy_payload, save_checkpoint
    from mappo_training.devices import resolve_device
    from mappo_training.run_folder import RunFolderError
    from mappo_training.trainer import train

    try:
        resolve_device(config.device, args.backend)
    except ValueError as err:
        print(f"spin-mappo-train: {err}", file=sys.stderr)
        return 2

    # The command's choice, not the library's: train() leaves the process's torch settings alone.
    torch.set_num_threads(max(1, args.threads))
    try:
        summary = train(
            config,
            args.out,
            resume=args.resume,
            progress=not args.no_progress,
            backend=args.backend,
            workers=args.workers,
            address=args.address,
            env_threads=args.env_threads,
        )
        if args.resume and summary["start_iteration"] == summary["iteration"]:
            print(
                f"spin-mappo-train: {args.out} has already done its {summary['frames']} frames: nothing to train "
                "(pass a larger --frames to extend it)",
                file=sys.stderr,
            )
        if args.export is not None:
            payload = load_checkpoint(args.out / "checkpoint.pt")
            save_checkpoint(policy_payload(payload, validated_n), args.export)
    except RunFolderError as err:
        print(f"spin-mappo-train: {err}", file=sys.stderr)
        return 2
    except (CheckpointError, OSError) as err:
        print(f"spin-mappo-train: {err}", file=sys.stderr)
        return 1
    print(_report(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
