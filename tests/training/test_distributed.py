"""Collection on Ray workers: shards that together are the local env, and a run on a local Ray instance."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from mappo_training import cli
from mappo_training.batched_env import BatchedSwarmEnv
from mappo_training.distributed import _shard_env, check_backend, make_collector, shard_spec
from mappo_training.networks import actor_net, env_info_of, make_actor
from mappo_training.trainer import train

from .conftest import tiny_config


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
def test_ray_workers_collect_what_the_local_env_would(ray_runtime, tmp_path: Path) -> None:
    cfg = tiny_config(n_envs=4, max_cycles=20, minibatch_frames=20)
    env = BatchedSwarmEnv(cfg.scenario, n_envs=4, seed=cfg.train_seed_base, max_cycles=20, agent_credit=True)
    actor = make_actor(actor_net(env_info_of(env.template), 32, 2, 0.6))
    local = next(iter(make_collector(env, actor, cfg, cfg.frames_per_batch, 0)))
    remote = make_collector(env, actor, cfg, cfg.frames_per_batch, 0, backend="ray", workers=2)
    try:
        batch = next(iter(remote))
    finally:
        remote.shutdown()
    assert batch.batch_size == local.batch_size == torch.Size([4, 20])
    # Same episode seeds in the same copy order: the starts agree exactly; the actions are sampled
    # in the workers, so what follows agrees in distribution only.
    key = ("agents", "observation")
    torch.testing.assert_close(batch.get(key)[:, 0], local.get(key)[:, 0], rtol=0, atol=0)
    assert bool((batch.get(("next", "done"))[:, -1]).all())


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray runtime at a time, on one worker
def test_a_run_on_ray_workers_trains_and_resumes_locally(ray_runtime, tmp_path: Path) -> None:
    cfg = tiny_config(iterations=2, n_envs=4, max_cycles=20, minibatch_frames=20)
    out = tmp_path / "run"
    # One Ray worker: the test above checks what two shards collect.
    summary = train(cfg, out, progress=False, backend="ray", workers=1)
    assert summary["iteration"] == 2 and summary["frames"] == 2 * 4 * 20
    assert np.isfinite(summary["eval"]["final_mean"])
    more = train(cfg.replace(total_frames=3 * 4 * 20), out, resume=True, progress=False)
    assert more["start_iteration"] == 2 and more["iteration"] == 3
    rows = (out / "train_log.csv").read_text().splitlines()
    assert len(rows) == 1 + 3
    assert json.loads((out / "summary.json").read_text())["frames"] == 3 * 4 * 20
