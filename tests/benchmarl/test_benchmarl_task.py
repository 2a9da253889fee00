"""The BenchMARL tasks: specs, seeds, errors, and tiny MAPPO / IPPO experiments.

These tests need the ``[benchmarl]`` extra, which cannot share an environment with the
``[train]`` extra (BenchMARL 1.5 pins torchrl < 0.12): ``.ci/run`` runs this folder in a
second virtual environment (see docs/benchmarl.md); the main suite leaves it out through
``norecursedirs``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from benchmarl.algorithms import IppoConfig, MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from torchrl.envs.utils import check_env_specs

import spin_envs
from mappo_training.batched_env import BatchedSwarmEnv
from mappo_training.benchmarl_task import SpinTask, SpinTaskClass
from mappo_training.config import TRAIN_SEED_STRIDE

torch.set_num_threads(1)

SMALL = {"n_agents": 4, "max_cycles": 20}


def test_tasks_are_the_builtin_scenarios():
    assert [task.name.lower() for task in SpinTask] == spin_envs.scenario_names()[:3]
    assert SpinTask.env_name() == "spin"
    assert SpinTask.TRACKING.get_task().config == {}
    assert SpinTask.COVERAGE.get_task({"n_agents": 5}).config == {"n_agents": 5}


@pytest.mark.parametrize("task", list(SpinTask))
def test_one_batched_env_whose_copies_are_seeded_apart(task):
    env = task.get_task(SMALL).get_env_fun(num_envs=3, continuous_actions=True, seed=7, device="cpu")()
    assert isinstance(env, BatchedSwarmEnv) and env.batch_size == torch.Size([3])
    obs = env.reset()["agents", "observation"].numpy()
    # Copy e plays episode seed (7 + 1)·10⁶ + e of the single env: all copies differ.
    for e in range(3):
        single = spin_envs.make(task.name.lower(), **SMALL)
        np.testing.assert_array_equal(obs[e], single.reset_arrays(seed=8 * TRAIN_SEED_STRIDE + e))
    assert not np.array_equal(obs[0], obs[1]) and not np.array_equal(obs[1], obs[2])
    check_env_specs(env)  # on the torchrl that BenchMARL brings


def test_specs_are_unbatched_and_the_state_is_separate():
    task = SpinTask.MULTI_GOAL.get_task(SMALL)
    env = task.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()
    obs_spec, state_spec, action_spec = task.observation_spec(env), task.state_spec(env), task.action_spec(env)
    assert set(obs_spec.keys()) == {"agents"}
    assert obs_spec["agents", "observation"].shape == (4, env.obs_dim)
    assert state_spec["state"].shape == (env.state_dim,)
    assert action_spec["agents", "action"].shape == (4, 5)
    assert task.group_map(env) == {"agents": [f"agent_{i}" for i in range(4)]}
    assert task.max_steps(env) == 20
    assert task.info_spec(env) is None and task.action_mask_spec(env) is None
    frame = SpinTaskClass.render_callback(None, env, None)
    assert frame.dtype == torch.uint8 and frame.shape[-1] == 3 and frame.ndim == 3


def test_errors_name_the_parameter():
    with pytest.raises(TypeError, match="n_agent"):
        SpinTask.TRACKING.get_task({"n_agent": 4})
    with pytest.raises(ValueError, match="coverage_credit"):
        SpinTask.COVERAGE.get_task({"coverage_credit": "nearest"})
    task = SpinTask.TRACKING.get_task(SMALL)
    with pytest.raises(ValueError, match="device='cuda'"):
        task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cuda")
    with pytest.raises(ValueError, match="continuous_actions=False"):
        task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")


def tiny_experiment(task, algorithm, folder: Path, seed: int = 0, frames: int = 240) -> Experiment:
    """Iterations of 4 copies x 20 steps (80 frames) up to ``frames``; evaluations of 2 episodes."""
    folder.mkdir(parents=True, exist_ok=True)
    config = ExperimentConfig.get_from_yaml()
    config.max_n_frames = frames
    config.on_policy_collected_frames_per_batch = 80
    config.on_policy_n_envs_per_worker = 4
    config.on_policy_n_minibatch_iters = 1
    config.on_policy_minibatch_size = 40
    config.evaluation_interval = 240
    config.evaluation_episodes = 2
    config.render = False
    config.loggers = ["csv"]
    config.save_folder = str(folder)
    model = MlpConfig(num_cells=[32], layer_class=torch.nn.Linear, activation_class=torch.nn.Tanh)
    return Experiment(
        task=task,
        algorithm_config=algorithm.get_from_yaml(),
        model_config=model,
        critic_model_config=model,
        seed=seed,
        config=config,
    )


@pytest.mark.parametrize(
    "task, algorithm",
    [(SpinTask.TRACKING, MappoConfig), (SpinTask.COVERAGE, IppoConfig), (SpinTask.MULTI_GOAL, MappoConfig)],
)
def test_a_tiny_experiment_trains_and_evaluates(tmp_path, task, algorithm):
    experiment = tiny_experiment(task.get_task(SMALL), algorithm, tmp_path)
    before = [p.detach().clone() for p in experiment.policy.parameters()]
    experiment.run()
    assert experiment.total_frames == 240 and experiment.n_iters_performed == 3
    after = list(experiment.policy.parameters())
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))
    # BenchMARL's JSON: one evaluation after the first iteration, one at the end, 2 episodes each,
    # which differ because the evaluation env's copies are seeded apart.
    (results,) = list(Path(experiment.folder_name).glob("*.json"))
    record = json.loads(results.read_text())["spin"][task.name.lower()][algorithm.associated_class().__name__.lower()]
    evaluations = [record["seed_0"][key] for key in ("step_0", "step_1")]
    assert [e["step_count"] for e in evaluations] == [80, 240]
    for evaluation in evaluations:
        returns = evaluation["return"]
        assert len(returns) == 2 and np.all(np.isfinite(returns)) and returns[0] != returns[1]


def test_same_seed_same_run_other_seed_other_run(tmp_path):
    def final_weights(seed: int, folder: str) -> list[torch.Tensor]:
        task = SpinTask.TRACKING.get_task(SMALL)
        experiment = tiny_experiment(task, MappoConfig, tmp_path / folder, seed, frames=80)
        experiment.run()
        return [p.detach().clone() for p in experiment.policy.parameters()]

    first, again, other = final_weights(0, "a"), final_weights(0, "b"), final_weights(1, "c")
    assert all(torch.equal(x, y) for x, y in zip(first, again, strict=True))
    assert not all(torch.equal(x, y) for x, y in zip(first, other, strict=True))
