"""Collection speed: the batched env path vs TorchRL's stock ``PettingZooWrapper``.

Counts team frames per second (one frame = one step of one env copy, all N agents) on
the same scenario, in the same process, with one torch thread:

* ``PettingZooWrapper(env, use_mask=False)``: the stock wrapper, which converts every
  agent's observation, reward and flags one agent at a time;
* ``BatchedSwarmEnv(E=1)`` and ``BatchedSwarmEnv(E=16)``: this project's batched env
  over ``SwarmEnv.reset_arrays`` / ``step_arrays``;

each with uniformly random actions (``env.rollout`` without a policy), and then the
training path itself: a TorchRL ``Collector`` with the MAPPO actor over
``BatchedSwarmEnv(E=16)``.

Usage::

    python benchmarks/mappo_collect.py [--scenario tracking] [--steps 600] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import torch


def _rate(fn, frames: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return frames / best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default=None, help="registered scenario (default: the first registered)")
    parser.add_argument("--steps", type=int, default=600, help="env steps per timed rollout")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats (best is reported)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)

    from tensordict.nn import set_composite_lp_aggregate
    from torchrl.collectors import Collector
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import spin_envs
    from mappo_training.batched_env import BatchedSwarmEnv
    from mappo_training.networks import actor_net, env_info_of, make_actor

    set_composite_lp_aggregate(False).set()
    args.scenario = args.scenario or spin_envs.scenario_names()[0]
    steps = args.steps
    rows: list[tuple[str, float]] = []

    stock = PettingZooWrapper(spin_envs.make(args.scenario), use_mask=False)
    stock.set_seed(0)
    rows.append(
        (
            "PettingZooWrapper(use_mask=False), 1 env",
            _rate(lambda: stock.rollout(steps, break_when_any_done=False), steps, args.repeats),
        )
    )
    for e in (1, 16):
        env = BatchedSwarmEnv(args.scenario, n_envs=e, seed=0)
        n = max(steps // e, 120)
        rows.append(
            (
                f"BatchedSwarmEnv, E={e}",
                _rate(lambda env=env, n=n: env.rollout(n, break_when_any_done=False), n * e, args.repeats),
            )
        )

    env = BatchedSwarmEnv(args.scenario, n_envs=16, seed=0)
    actor = make_actor(actor_net(env_info_of(env.template), 128, 2, 0.6))
    frames = 16 * 120

    def collect() -> None:
        collector = Collector(
            env, actor, frames_per_batch=frames, total_frames=frames, auto_register_policy_transforms=False
        )
        for _ in collector:
            pass
        collector.shutdown()

    rows.append(("Collector + MAPPO actor, BatchedSwarmEnv E=16", _rate(collect, frames, args.repeats)))

    base = rows[0][1]
    print(f"scenario={args.scenario} N={env.n_agents} torch threads=1")
    print("| path | team frames/s | vs stock |\n|---|---:|---:|")
    for name, rate in rows:
        print(f"| {name} | {rate:,.0f} | {rate / base:.1f}x |")


if __name__ == "__main__":
    main()
