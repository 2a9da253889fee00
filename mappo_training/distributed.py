"""Where the trainer collects: in its own process, or on Ray workers (``--backend ray``).

``local`` is TorchRL's :class:`~torchrl.collectors.Collector` over the trainer's own
:class:`~mappo_training.batched_env.BatchedSwarmEnv` of ``n_envs`` copies.

``ray`` is TorchRL's :class:`~torchrl.collectors.distributed.RayCollector`: ``workers`` Ray
actors, each a ``Collector`` over a *shard* of ``n_envs / workers`` copies (a
``BatchedSwarmEnv`` with ``shard=(w · n_envs / workers, n_envs)``), started on a local Ray
instance (``ray.init(num_cpus=workers)``) or on the cluster at ``address``. The collector
runs in sync mode: every iteration each worker plays one episode per copy with the weights
the trainer sent after its last update (``update_policy_weights_``), and the shards' batches
``(workers, n_envs / workers, T)`` are joined into the ``(n_envs, T)`` batch a local run
collects. The shards' episode seeds are exactly the local run's (copy ``c`` of round ``i``
gets ``train_seed_base + i · n_envs + c`` either way, resumed runs included), and the
actions are sampled in the workers from the same policy, so a Ray run is a local run with
other sampling noise: equal in distribution, not bit for bit.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from mappo_training.config import TrainConfig

if TYPE_CHECKING:  # torch is imported where it is used, so that check_backend is instant for the CLI
    from tensordict import TensorDictBase

    from mappo_training.batched_env import BatchedSwarmEnv

#: Collection backends of :func:`make_collector`.
BACKENDS = ("local", "ray")


def shard_spec(env: BatchedSwarmEnv) -> dict[str, Any]:
    """What a worker needs to rebuild ``env``'s copies: scenario, seed base, credit, full env config."""
    return {
        "scenario": env.scenario_name,
        "seed": env.episode_seed_base,
        "agent_credit": env.agent_credit,
        "coverage_credit": env.coverage_credit,
        "config": dataclasses.asdict(env.template.config),
    }


def _shard_env(spec: dict[str, Any], worker: int, workers: int, run_copies: int, rounds_done: int) -> BatchedSwarmEnv:
    """Worker ``worker``'s shard of the run's copies, its seed stream after ``rounds_done`` rounds."""
    import torch

    from mappo_training.batched_env import BatchedSwarmEnv

    torch.set_num_threads(1)
    size = run_copies // workers
    env = BatchedSwarmEnv(
        spec["scenario"],
        n_envs=size,
        seed=spec["seed"],
        agent_credit=spec["agent_credit"],
        coverage_credit=spec["coverage_credit"],
        shard=(worker * size, run_copies),
        threads=1,  # one worker per core already: threads of its own would oversubscribe them
        **spec["config"],
    )
    env.episode_counter = rounds_done * size
    return env


class RayShardCollector:
    """A sync :class:`RayCollector` over ``workers`` shards, yielding ``(n_envs, T)`` batches."""

    def __init__(
        self,
        env: BatchedSwarmEnv,
        cfg: TrainConfig,
        policy: Any,
        frames: int,
        rounds_done: int,
        workers: int,
        address: str | None,
    ) -> None:
        import ray
        from torchrl.collectors.distributed import RayCollector

        if ray.is_initialized():  # a runtime the caller started (and will shut down) is used as it is
            init: dict[str, Any] = {}
        elif address is not None:
            init = {"address": address, "log_to_driver": False}
        else:
            init = {"num_cpus": workers, "include_dashboard": False, "log_to_driver": False}
        spec = shard_spec(env)
        makers = [functools.partial(_shard_env, spec, w, workers, cfg.n_envs, rounds_done) for w in range(workers)]
        self._collector = RayCollector(
            makers,
            policy=policy,
            frames_per_batch=cfg.frames_per_batch,
            total_frames=frames,
            sync=True,
            ray_init_config=init,
            remote_configs={"num_cpus": 1},
            collector_kwargs={"auto_register_policy_transforms": False},
        )
        self._policy = policy
        self._collector.update_policy_weights_(policy)  # the workers start from the trainer's weights

    def __iter__(self) -> Iterator[TensorDictBase]:
        for data in self._collector:
            yield data.reshape(-1, *data.shape[2:])  # (workers, E / workers, T) -> (E, T), copy order

    def update_policy_weights_(self) -> None:
        self._collector.update_policy_weights_(self._policy)

    def shutdown(self) -> None:
        self._collector.shutdown()


def check_backend(backend: str, workers: int, n_envs: int) -> None:
    """Refuse an unknown backend, or Ray workers that do not split the copies evenly.

    Raises:
        ValueError: naming the parameter, the value and what is allowed.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is invalid: expected one of {list(BACKENDS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers={workers!r} is invalid: expected an integer >= 1")
    if backend == "ray" and n_envs % workers:
        raise ValueError(
            f"workers={workers} is invalid for n_envs={n_envs}: each Ray worker steps n_envs / workers copies, "
            "so workers must divide n_envs"
        )


def make_collector(
    env: BatchedSwarmEnv,
    policy: Any,
    cfg: TrainConfig,
    frames: int,
    rounds_done: int,
    backend: str = "local",
    workers: int = 2,
    address: str | None = None,
    device: Any = "cpu",
) -> Any:
    """The collector of a run: ``frames`` more team frames, ``cfg.frames_per_batch`` per iteration.

    Args:
        env: The trainer's own env (collected from with ``backend="local"``; the Ray shards
            are built with its scenario, seed base, credit and env config).
        policy: The trainer's actor (its weights are sent to Ray workers after each update).
        cfg: The run's config.
        frames: Team frames still to collect.
        rounds_done: Iterations already done (where a resumed run's seed stream continues).
        backend: ``"local"`` or ``"ray"``.
        workers: Ray workers (``ray`` only); must divide ``cfg.n_envs``.
        address: A running Ray cluster's address; ``None`` starts a local Ray instance.
        device: The learner's device (a ``torch.device`` or its name), where ``policy`` lives and the
            batches are stored; the env steps on the CPU and its tensors are moved there. ``"ray"``
            takes the CPU only (:func:`mappo_training.devices.check_backend_device`).
    """
    import torch

    from mappo_training.devices import check_backend_device

    check_backend(backend, workers, cfg.n_envs)
    check_backend_device(backend, torch.device(device))
    if backend == "local":
        from torchrl.collectors import Collector

        return Collector(
            env,
            policy,
            frames_per_batch=cfg.frames_per_batch,
            total_frames=frames,
            env_device="cpu",
            policy_device=device,
            storing_device=device,
            auto_register_policy_transforms=False,
        )
    return RayShardCollector(env, cfg, policy, frames, rounds_done, workers, address)
