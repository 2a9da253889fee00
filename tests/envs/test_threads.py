"""The batched world on several threads: the same episodes bit for bit, and the thread option's guards."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pytest

import spin_envs
from spin_envs import kernels
from spin_envs.kernels import parallel
from spin_envs.kernels.parallel import AUTO_MIN_AGENT_COPIES, AUTO_MIN_AGENT_PAIRS, resolve_threads, using_threads
from spin_envs.world import BatchedWorld

ROOT = Path(__file__).resolve().parents[2]
MOST = kernels.available_threads()

# Every stage of a step: both exclusion modes, the three scenarios' targets and rewards, the
# grid path of the peer search (N above the dense limit), the stress layers, recorded target
# paths, next-step autoreset, the five faults, the safety penalties, and a copy count that no
# thread count divides.
CASES: dict[str, dict[str, Any]] = {
    "tracking-vectorized": {"env_id": "tracking", "num_envs": 7, "n_agents": 6},
    "coverage-sequential": {"env_id": "coverage", "num_envs": 5, "n_agents": 8, "exclusion": "sequential"},
    "multi_goal-stress": {"env_id": "multi_goal", "num_envs": 6, "n_agents": 9, "noise_sigma": 0.7, "dropout_rate": 0.2},
    "tracking-grid": {"env_id": "tracking", "num_envs": 3, "n_agents": kernels.DENSE_MAX + 20, "arena_size": 400.0},
    "multi_goal-grid-sequential": {
        "env_id": "multi_goal", "num_envs": 4, "n_agents": kernels.DENSE_MAX + 9, "arena_size": 400.0,
        "exclusion": "sequential",
    },
    "coverage-faults": {
        "env_id": "coverage", "num_envs": 5, "n_agents": 8, "noise_sigma": 0.5, "attrition_rate": 0.5,
        "stuck_rate": 0.3, "byzantine_rate": 0.5, "obs_delay": 2, "link_loss": 0.3,
    },
    # Safety penalties, with no exclusion so that bodies do overlap: the pair scan and the grid.
    "tracking-penalties": {
        "env_id": "tracking", "num_envs": 5, "n_agents": 12, "arena_size": 40.0, "exclusion_sweeps": 0,
        "overlap_penalty": 0.3, "wall_penalty": 0.2,
    },
    "coverage-penalties-grid-faults": {
        "env_id": "coverage", "num_envs": 3, "n_agents": kernels.DENSE_MAX + 20, "exclusion_sweeps": 0,
        "overlap_penalty": 0.3, "wall_penalty": 0.2, "attrition_rate": 0.5,
    },
}  # fmt: skip


def rollout_digest(case: dict[str, Any], threads: int, steps: int = 25) -> str:
    """A hash of every observation, reward and flag of a seeded rollout with ``threads`` threads."""
    env = spin_envs.make_vec(**case, max_cycles=10, threads=threads)
    assert env.world.threads == min(threads, env.num_envs)
    n = env.config.n_agents
    rng = np.random.default_rng(7)
    digest = hashlib.sha256()
    obs, _ = env.reset(seed=list(range(100, 100 + env.num_envs)))
    digest.update(obs.tobytes())
    path = np.linspace(10.0, 40.0, 11 * env.world.n_targets * 2).reshape(11, env.world.n_targets, 2)  # T + 1 steps
    env.world.reset([1], [5], [{"target_path": path}])
    for _ in range(steps):  # max_cycles=10: copies truncate and autoreset on the way
        actions = rng.random((env.num_envs, n, 5)).astype(np.float32)
        obs, reward, term, trunc, _ = env.step(actions)
        world = env.world
        penalties = () if world.penalties is None else (world.penalties, world.task_reward)
        for array in (obs, reward, term, trunc, world.positions, world.velocities, world.targets, *penalties):
            digest.update(np.ascontiguousarray(array).tobytes())
    digest.update(env.world.task_metric().tobytes())
    return digest.hexdigest()


@pytest.mark.parametrize("name", list(CASES))
def test_two_threads_play_the_one_thread_episodes_bit_for_bit(name: str) -> None:
    assert MOST >= 2, "numba offers one thread here; the comparison needs two (NUMBA_NUM_THREADS)"
    assert rollout_digest(CASES[name], 2) == rollout_digest(CASES[name], 1)


@pytest.mark.slow
def test_one_two_and_three_threads_agree_in_a_process_that_allows_three() -> None:
    code = (
        "import json, sys\n"
        "sys.path.insert(0, 'tests/envs')\n"
        "from test_threads import CASES, rollout_digest\n"
        "print(json.dumps({name: [rollout_digest(case, t) for t in (1, 2, 3)] for name, case in CASES.items()}))\n"
    )
    env = {**os.environ, "NUMBA_NUM_THREADS": "3", "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    digests = json.loads(out.stdout.splitlines()[-1])
    assert set(digests) == set(CASES)
    for name, (one, two, three) in digests.items():
        assert one == two == three, name


def test_the_single_env_and_small_batches_stay_on_one_thread() -> None:
    assert spin_envs.make("tracking").unwrapped.world.threads == 1
    assert spin_envs.make_vec("tracking", num_envs=4).world.threads == 1


def test_auto_uses_every_thread_exactly_from_the_threshold_of_a_fast_layer(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(parallel, "_fast_layer", lambda: True)
    assert resolve_threads(None, 2, AUTO_MIN_AGENT_COPIES // 2) == min(MOST, 2)
    assert resolve_threads(None, 2, AUTO_MIN_AGENT_COPIES // 2 - 1) == 1
    assert resolve_threads(None, AUTO_MIN_AGENT_COPIES, 1) == MOST
    assert resolve_threads(None, 1, 10 * AUTO_MIN_AGENT_COPIES) == 1  # one copy: nothing to split


def test_auto_on_the_work_queue_counts_agent_pairs_exactly_from_the_threshold(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(parallel, "_fast_layer", lambda: False)
    e = AUTO_MIN_AGENT_PAIRS // 100**2
    assert resolve_threads(None, e, 100) == min(MOST, e)
    assert resolve_threads(None, e - 1, 100) == 1
    assert resolve_threads(None, 4096, 10) == 1  # many copies of small swarms: the queue's launches cost more


@pytest.mark.slow
@pytest.mark.parametrize("layer", ["", "workqueue", "omp"])
def test_a_threaded_world_leaves_torchs_threads_and_uses_the_layer_asked_for(layer: str) -> None:
    code = (
        "import torch; torch.set_num_threads(1)\n"
        "import numba, numpy as np, spin_envs\n"
        "env = spin_envs.make_vec('tracking', num_envs=8, n_agents=4, threads=2)\n"
        "env.reset(seed=0); env.step(np.zeros((8, 4, 5), np.float32))\n"
        "print(numba.threading_layer(), torch.get_num_threads())\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    env.update({"NUMBA_NUM_THREADS": "2", "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])})
    if layer:
        env["NUMBA_THREADING_LAYER"] = layer
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    used, torch_threads = out.stdout.split()
    assert used == (layer or "workqueue")
    if used == "workqueue":  # OpenMP shares its runtime with torch: that is why it is not the default
        assert torch_threads == "1"


def test_never_more_threads_than_copies() -> None:
    assert resolve_threads(MOST, 1, 10) == 1
    assert resolve_threads(1, 100, 100) == 1


@pytest.mark.parametrize("threads", [0, -1, MOST + 1, 1.5, True, "2"])
def test_a_bad_thread_count_is_refused_with_its_range(threads: Any) -> None:
    message = f"threads={threads!r} is invalid: expected None (auto) or an integer in [1, {MOST}]"
    with pytest.raises(ValueError, match=f"^{__import__('re').escape(message)}"):
        spin_envs.make_vec("tracking", num_envs=4, threads=threads)
    with pytest.raises(ValueError, match="NUMBA_NUM_THREADS caps it"):
        BatchedWorld(
            spin_envs.get_scenario("tracking"), spin_envs.make("tracking").unwrapped.config, 4, threads=threads
        )


def test_using_threads_restores_what_was_before_and_refuses_a_bad_count() -> None:
    before = numba.get_num_threads()
    assert kernels.current_threads() == 1
    with using_threads(MOST):
        assert kernels.current_threads() == MOST and numba.get_num_threads() == MOST
        with using_threads(1):
            assert kernels.current_threads() == 1
        assert kernels.current_threads() == MOST
    assert kernels.current_threads() == 1 and numba.get_num_threads() == before
    for bad in (0, MOST + 1):
        with pytest.raises(ValueError, match=rf"^threads={bad} is invalid: expected an integer in \[1, {MOST}\]$"):
            with using_threads(bad):
                pass


def test_a_world_steps_on_its_threads_only_inside_its_own_calls() -> None:
    env = spin_envs.make_vec("tracking", num_envs=8, n_agents=5, threads=MOST)
    env.reset(seed=0)
    env.step(np.zeros((8, 5, 5), np.float32))
    assert kernels.current_threads() == 1  # the caller's kernels are untouched afterwards


def test_worlds_stepped_from_two_python_threads_at_once_agree_with_one() -> None:
    case = CASES["tracking-vectorized"]
    expected = rollout_digest(case, 1)
    got: list[str] = []
    workers = [threading.Thread(target=lambda: got.append(rollout_digest(case, 2))) for _ in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert got == [expected, expected]


def test_the_trainer_env_takes_the_option_and_its_ray_shards_use_one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    from mappo_training.batched_env import BatchedSwarmEnv
    from mappo_training.distributed import _shard_env, shard_spec

    assert BatchedSwarmEnv("tracking", n_envs=4, threads=2).world.threads == min(2, MOST)
    monkeypatch.setattr(parallel, "_fast_layer", lambda: True)
    whole = BatchedSwarmEnv("tracking", n_envs=2 * (AUTO_MIN_AGENT_COPIES // 10 + 1), n_agents=10)
    assert whole.world.threads == MOST  # auto: big enough for every thread
    shard = _shard_env(shard_spec(whole), 0, 2, whole.n_envs, 0)
    assert shard.n_envs * 10 >= AUTO_MIN_AGENT_COPIES and shard.world.threads == 1


@pytest.mark.parametrize("given", ["0", str(MOST + 1), "two"])
def test_the_trainer_command_refuses_a_bad_env_thread_count(given: str, capsys: pytest.CaptureFixture[str]) -> None:
    from mappo_training.cli import build_parser

    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(["--scenario", "tracking", "--out", "run", "--env-threads", given])
    assert exit_info.value.code == 2
    assert f"expected an integer in [1, {MOST}] (NUMBA_NUM_THREADS caps it), got {given!r}" in capsys.readouterr().err


def test_the_trainer_command_takes_an_env_thread_count(tmp_path: Path) -> None:
    from mappo_training.cli import build_parser

    required = ["--scenario", "tracking", "--out", str(tmp_path / "run")]
    assert build_parser().parse_args([*required, "--env-threads", str(MOST)]).env_threads == MOST
    assert build_parser().parse_args(required).env_threads is None


def test_a_threaded_world_launches_its_chunked_kernels_and_puts_the_serial_ones_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    launches: list[int] = []

    class CountingLock:
        def __enter__(self) -> None:
            launches.append(1)

        def __exit__(self, *exc: object) -> None:
            return None

    serial = kernels.integrate
    monkeypatch.setattr(parallel, "_launch", CountingLock())
    env = spin_envs.make_vec("coverage", num_envs=4, n_agents=6, threads=2, noise_sigma=0.5)
    env.reset(seed=0)
    before = len(launches)
    env.step(np.zeros((4, 6, 5), np.float32))
    # motion, exclusion, observations, noise, the reward's lattice pass: each a chunked launch
    assert len(launches) - before >= 5
    assert kernels.integrate is serial  # no world has its threads open any more
    single = spin_envs.make("coverage", n_agents=6)
    single.reset(seed=0)
    count = len(launches)
    single.step({a: np.zeros(5, np.float32) for a in single.agents})
    assert len(launches) == count  # the single env never launches
