"""Collection on Ray workers: shards that together are the local env, and a run on a local Ray instance."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from tensordict import TensorDictBase

from mappo_training import cli, trainer
from mappo_training.batched_env import BatchedSwarmEnv
from mappo_training.distributed import _shard_env, check_backend, make_collector, shard_spec
from mappo_training.networks import actor_net, env_info_of, make_actor
from mappo_training.trainer import train

from .conftest import tiny_config


class _Recorded:
    """A collector whose batches are also appended (cloned) to ``into``; everything else is ``inner``'s."""

    def __init__(self, inner: Any, into: list[TensorDictBase]) -> None:
        self._inner, self._into = inner, into

    def __iter__(self) -> Iterator[TensorDictBase]:
        for batch in self._inner:
            self._into.append(batch.clone())
            yield batch

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


def _starts(env: BatchedSwarmEnv, rounds: int) -> list[np.ndarray]:
    out = []
    for _ in range(rounds):
        out.append(env.reset().get(("agents", "observation")).numpy().copy())
    return out


def test_shards_play_the_episodes_of_the_whole_env() -> None:
    whole = BatchedSwarmEnv("multi_goal", n_envs=6, seed=1_000_000, n_agents=5)
    spec = shard_spec(whole)
    shards = [_shard_env(spec, w, 3, 6, 0) for w in range(3)]
    expected = _starts(whole, 3)
    got = [_starts(s, 3) for s in shards]
    for r in range(3):  # round r: the shards' copies side by side are the whole env's
        np.testing.assert_array_equal(np.concatenate([g[r] for g in got]), expected[r])
    # A shard resumed after 3 rounds continues the whole env's seed stream.
    np.testing.assert_array_equal(_starts(_shard_env(spec, 1, 3, 6, 3), 1)[0], _starts(whole, 1)[0][2:4])


@pytest.mark.parametrize(
    ("backend", "workers", "n_envs", "match"),
    [("dask", 2, 4, "backend='dask' is invalid"), ("ray", 3, 4, "workers must divide n_envs"), ("ray", 0, 4, ">= 1")],
)
def test_bad_backend_settings_are_refused(backend: str, workers: int, n_envs: int, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        check_backend(backend, workers, n_envs)


def test_cli_refuses_workers_that_do_not_divide_the_copies(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    argv = ["--scenario", "tracking", "--out", str(tmp_path / "run"), "--backend", "ray", "--workers", "3"]
    assert cli.main(argv) == 2
    assert "workers must divide n_envs" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray runtime at a time, on one worker
def test_a_run_on_two_ray_workers_collects_the_local_episodes_trains_and_resumes_locally(
    ray_runtime, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # One run covers both: starting Ray actors (each imports torch and TorchRL) is the cost here.
    cfg = tiny_config(iterations=2, n_envs=4, max_cycles=20, minibatch_frames=20)
    env = BatchedSwarmEnv(cfg.scenario, n_envs=4, seed=cfg.train_seed_base, max_cycles=20, agent_credit=True)
    actor = make_actor(actor_net(env_info_of(env.template), 32, 2, 0.6))
    local = make_collector(env, actor, cfg, cfg.total_frames, 0)
    local_batches = [batch.clone() for batch in local]
    backends: list[tuple[str, int]] = []
    batches: list[TensorDictBase] = []

    def recorded(*args: Any, **kwargs: Any) -> _Recorded:  # the trainer's own collector, its batches kept
        backends.append((kwargs["backend"], kwargs["workers"]))
        return _Recorded(make_collector(*args, **kwargs), batches)

    monkeypatch.setattr(trainer, "make_collector", recorded)
    out = tmp_path / "run"
    summary = train(cfg, out, progress=False, backend="ray", workers=2)
    assert backends == [("ray", 2)]
    assert summary["iteration"] == 2 and summary["frames"] == 2 * 4 * 20
    assert np.isfinite(summary["eval"]["final_mean"])
    key = ("agents", "observation")
    assert len(batches) == len(local_batches) == 2
    for remote, here in zip(batches, local_batches, strict=True):
        assert remote.batch_size == here.batch_size == torch.Size([4, 20])
        # Same episode seeds in the same copy order: the starts agree exactly; the actions are
        # sampled in the workers, so what follows agrees in distribution only.
        torch.testing.assert_close(remote.get(key)[:, 0], here.get(key)[:, 0], rtol=0, atol=0)
        assert bool((remote.get(("next", "done"))[:, -1]).all())
    assert not torch.equal(batches[0].get(key)[:, 0], batches[1].get(key)[:, 0])

    more = train(cfg.replace(total_frames=3 * 4 * 20), out, resume=True, progress=False)
    assert backends[-1][0] == "local"
    assert more["start_iteration"] == 2 and more["iteration"] == 3
    rows = (out / "train_log.csv").read_text().splitlines()
    assert len(rows) == 1 + 3
    assert json.loads((out / "summary.json").read_text())["frames"] == 3 * 4 * 20
