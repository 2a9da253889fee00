"""BenchMARL tasks for the spin-bench scenarios, stepped as one batched world.

BenchMARL (https://github.com/facebookresearch/BenchMARL) keeps algorithm, task and
experiment apart; this module is the task side. :class:`SpinTask` lists the built-in
scenarios, :class:`SpinTaskClass` builds their envs::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from mappo_training.benchmarl_task import SpinTask

    task = SpinTask.TRACKING.get_task({"n_agents": 25, "arena_size": 100.0})
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=ExperimentConfig.get_from_yaml()).run()

A task's config holds fields of the scenario's config dataclass (``n_agents``,
``max_cycles``, ``arena_size`` …; a misspelled one is an error) plus ``agent_credit`` and
``coverage_credit`` of :class:`~mappo_training.batched_env.BatchedSwarmEnv`. Without a
config a task takes the paper's defaults (BenchMARL's own tasks read a YAML file in
BenchMARL's package; these have none).

**Vectorised.** Every env BenchMARL asks for is one :class:`BatchedSwarmEnv` with batch
size ``(num_envs,)``: BenchMARL then steps it as it steps VMAS, without ``SerialEnv``.

**Seeds.** Episode ``j`` (counted over all copies, in reset order) is reset with
``(seed + 1) · 10⁶ + j``, so the copies play different episodes (a wrapper that gives every
copy the experiment's seed, as BenchMARL's PettingZoo tasks do through ``SerialEnv``, plays
one episode ``E`` times), none of them an evaluation seed of the leaderboard (0 … 4) or of
``mappo_training``. BenchMARL builds its evaluation env with
the same seed, so evaluation replays the first training episodes; with
``evaluation_static`` it replays them at every evaluation.

BenchMARL 1.5 needs torchrl < 0.12, the ``[train]`` extra torchrl 0.14: install the
``[benchmarl]`` extra in its own environment (docs/benchmarl.md).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

# BenchMARL first: without it (and so without its torchrl), the user learns which extra to install.
try:
    from benchmarl.environments.common import Task, TaskClass
except ImportError as err:
    raise ImportError(
        "mappo_training.benchmarl_task needs BenchMARL, which is not installed: pip install 'spin-bench[benchmarl]' "
        "in an environment of its own (BenchMARL 1.5 pins torchrl<0.12, the [train] extra needs torchrl 0.14; "
        "see docs/benchmarl.md)"
    ) from err

import torch
from torchrl.data import Composite
from torchrl.envs import EnvBase

from mappo_training.batched_env import BatchedSwarmEnv
from mappo_training.config import TRAIN_SEED_STRIDE
from spin_envs.render import Renderer

#: The group BenchMARL trains: every agent of a swarm shares one group (and so one policy).
GROUP = "agents"


def _batched(env: EnvBase) -> BatchedSwarmEnv:
    """The :class:`BatchedSwarmEnv` under BenchMARL's ``TransformedEnv`` layers."""
    base = env
    while not isinstance(base, BatchedSwarmEnv):
        if not hasattr(base, "base_env"):
            raise TypeError(f"env is a {type(env).__name__} with no BatchedSwarmEnv underneath")
        base = base.base_env
    return base


class SpinTaskClass(TaskClass):
    """One spin-bench scenario as a BenchMARL task.

    Args:
        name: The scenario's short name in upper case (``"TRACKING"``, or a scenario added
            with ``spin_envs.register``, e.g. ``"MY_SCENARIO"``).
        config: Scenario config fields and ``agent_credit`` / ``coverage_credit``; ``None``
            or ``{}`` for the scenario's defaults.
    """

    def __init__(self, name: str, config: dict[str, Any] | None) -> None:
        super().__init__(name=name, config=dict(config or {}))
        # Build one small env now, so that a misspelled key or bad value fails here and not
        # inside BenchMARL's experiment set-up.
        BatchedSwarmEnv(self.scenario, n_envs=1, **self.config)

    @property
    def scenario(self) -> str:
        """The spin_envs scenario name (``tracking``, ``coverage``, ``multi_goal`` …)."""
        return self.name.lower()

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        """A factory of one :class:`BatchedSwarmEnv` of ``num_envs`` copies (see the module doc for seeds).

        Raises:
            ValueError: for discrete actions or a device other than the CPU.
        """
        if not continuous_actions:
            raise ValueError("continuous_actions=False is invalid: spin-bench actions are continuous, in [0, 1]^5")
        if torch.device(device).type != "cpu":
            raise ValueError(
                f"device={device!r} is invalid: the swarm world steps on the CPU; set the experiment's "
                "sampling_device='cpu' (train_device may still be a GPU)"
            )
        config = copy.deepcopy(self.config)
        seed_base = None if seed is None else (seed + 1) * TRAIN_SEED_STRIDE
        scenario = self.scenario
        return lambda: BatchedSwarmEnv(scenario, n_envs=num_envs, seed=seed_base, **config)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(_batched(env).config.max_cycles)

    def has_render(self, env: EnvBase) -> bool:
        return True

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {GROUP: list(_batched(env).template.possible_agents)}

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        del spec["state"]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def state_spec(self, env: EnvBase) -> Composite | None:
        # The global state (SwarmEnv.state()) for centralised critics such as MAPPO's.
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "spin"

    @staticmethod
    def render_callback(experiment: Any, env: EnvBase, data: Any) -> torch.Tensor:
        """The first copy's frame ``(H, W, 3)`` uint8, drawn by the env's own renderer."""
        batched = _batched(env)
        cfg = batched.config
        renderer = Renderer(cfg.arena_size, cfg.body_radius, cfg.sense_radius, k_max=cfg.k_max)
        frame = renderer.frame(batched.world.positions[0], batched.world.targets[0], batched.template.scenario)
        return torch.from_numpy(frame)


class SpinTask(Task):
    """The built-in spin-bench scenarios as BenchMARL tasks (``SpinTask.TRACKING.get_task()``)."""

    TRACKING = None
    COVERAGE = None
    MULTI_GOAL = None

    @staticmethod
    def associated_class() -> type[SpinTaskClass]:
        return SpinTaskClass

    def get_task(self, config: dict[str, Any] | None = None) -> SpinTaskClass:
        """The task with ``config`` (scenario fields, ``agent_credit``, ``coverage_credit``); ``None``: defaults."""
        return SpinTaskClass(name=self.name, config=config)

    def get_from_yaml(self, path: str | None = None) -> SpinTaskClass:
        """The task with the config in the YAML file ``path``; without one, the scenario's defaults."""
        if path is None:
            return self.get_task()
        from benchmarl.utils import _read_yaml_config

        return self.get_task(dict(_read_yaml_config(path)))
