"""The observation-only view of an env that every policy factory receives (the leaderboard's rule).

A policy is scored on what it does with its observations, so the factory that builds it,
and the policy itself, get a :class:`PolicyEnvView` instead of the live env: the agent
names, the spaces, the scenario's config and description, the observation layout and the
horizon. The true state is not in it: reading ``positions``, ``velocities``, ``targets``,
``state()``, ``task_metric()``, the world or the raw env behind the wrappers (``env``,
``unwrapped`` is the view itself) raises :class:`EnvStateHidden`, which says so. Only the
evaluator holds the live env; for a third-party policy it lives in another process
altogether (:mod:`leaderboard.sandbox.host`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gymnasium import spaces

import spin_envs
from spin_envs.config import WorldConfig

__all__ = ["EnvDescription", "EnvStateHidden", "PolicyEnvView"]

#: Attributes of the live env that carry (or reach) the true state, or change the episode.
HIDDEN: frozenset[str] = frozenset(
    {
        "positions", "velocities", "targets", "state", "state_space", "task_metric", "timestep", "world",
        "env", "aec_env", "parallel_env", "np_random", "np_random_seed", "reset", "reset_arrays", "step",
        "step_arrays", "render", "close", "seed_stress", "_positions", "_velocities", "_targets", "_task",
    }
)  # fmt: skip


class EnvStateHidden(AttributeError):
    """A policy asked the observation-only view for the true state of the env."""


@dataclass(frozen=True, eq=False)
class EnvDescription:
    """Everything a policy may know about an env besides its observations (picklable, state-free).

    Attributes:
        scenario: The scenario's short name (``tracking`` …, ``spin_envs.scenario_names()``).
        description: The scenario's one-line summary from the registry.
        config: The scenario's frozen config (``n_agents``, ``arena_size``, ``k_max`` …).
        agents: Agent names in index order.
        observation_space: Every agent's observation space.
        action_space: Every agent's action space, ``Box(0, 1, (5,))``.
        n_targets: Target points ``M`` in an observation.
        obs_dim: Observation length.
        layout: Named slices of an observation vector.
        max_cycles: The horizon ``T``.
        metadata: The env's PettingZoo metadata.
    """

    scenario: str
    description: str
    config: WorldConfig
    agents: tuple[str, ...]
    observation_space: spaces.Box
    action_space: spaces.Box
    n_targets: int
    obs_dim: int
    layout: dict[str, slice]
    max_cycles: int
    metadata: dict[str, Any]

    @classmethod
    def of(cls, env: Any) -> EnvDescription:
        """Describe a spin_envs parallel env (possibly wrapped) without keeping any reference to it."""
        base = env.unwrapped
        agents = tuple(base.possible_agents)
        entry = spin_envs.REGISTRY.get(spin_envs.resolve_id(base.scenario_name))
        return cls(
            scenario=base.scenario_name,
            description=entry.summary if entry is not None else "",
            config=base.config,
            agents=agents,
            observation_space=env.observation_space(agents[0]),
            action_space=env.action_space(agents[0]),
            n_targets=int(base.n_targets),
            obs_dim=int(base.obs_dim),
            layout=dict(base.layout),
            max_cycles=int(base.max_cycles),
            metadata=dict(getattr(env, "metadata", {})),
        )


class PolicyEnvView:
    """What a policy factory gets instead of the env: its description, never its state.

    It answers the parts of the PettingZoo API that describe an env (``possible_agents``,
    ``agents``, ``num_agents``, ``observation_space(agent)``, ``action_space(agent)``,
    ``observation_spaces``, ``action_spaces``, ``metadata``, ``max_cycles``) and the spin_envs
    ones a controller is built from (``config``, ``scenario_name``, ``description``,
    ``n_targets``, ``obs_dim``, ``layout``); ``unwrapped`` is the view itself, so
    :meth:`spin_policies.PolicyContext.from_env` works on it.

    Args:
        description: The env's description.
    """

    __slots__ = ("_description",)

    def __init__(self, description: EnvDescription) -> None:
        object.__setattr__(self, "_description", description)

    # ------------------------------------------------------------ description
    @property
    def description(self) -> str:
        """The scenario's one-line summary."""
        return self._description.description

    @property
    def scenario_name(self) -> str:
        return self._description.scenario

    @property
    def config(self) -> WorldConfig:
        return self._description.config

    @property
    def possible_agents(self) -> list[str]:
        return list(self._description.agents)

    @property
    def agents(self) -> list[str]:
        """Every agent: none leaves an episode before the horizon."""
        return list(self._description.agents)

    @property
    def num_agents(self) -> int:
        return len(self._description.agents)

    @property
    def max_num_agents(self) -> int:
        return len(self._description.agents)

    @property
    def n_targets(self) -> int:
        return self._description.n_targets

    @property
    def obs_dim(self) -> int:
        return self._description.obs_dim

    @property
    def layout(self) -> dict[str, slice]:
        return dict(self._description.layout)

    @property
    def max_cycles(self) -> int:
        return self._description.max_cycles

    @property
    def metadata(self) -> dict[str, Any]:
        return dict(self._description.metadata)

    @property
    def unwrapped(self) -> PolicyEnvView:
        """The view itself: there is no raw env behind it."""
        return self

    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._description.observation_space

    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._description.action_space

    @property
    def observation_spaces(self) -> dict[str, spaces.Box]:
        return dict.fromkeys(self._description.agents, self._description.observation_space)

    @property
    def action_spaces(self) -> dict[str, spaces.Box]:
        return dict.fromkeys(self._description.agents, self._description.action_space)

    def _check_agent(self, agent: str) -> None:
        if agent not in self._description.agents:
            raise KeyError(f"unknown agent {agent!r}: expected one of agent_0 … agent_{self.num_agents - 1}")

    # ---------------------------------------------------------------- refusals
    def __getattr__(self, name: str) -> Any:
        if name in HIDDEN:
            raise EnvStateHidden(
                f"env.{name} is not available to a policy: the leaderboard gives policies an observation-only "
                "view of the env (agent names, spaces, config, scenario description); act on the observations "
                "passed to act() (see 'The rules of the leaderboard' in docs/leaderboard.md)"
            )
        raise AttributeError(
            f"the observation-only env view has no attribute {name!r}; it offers possible_agents, agents, "
            "num_agents, observation_space(), action_space(), config, scenario_name, description, n_targets, "
            "obs_dim, layout, max_cycles and metadata"
        )

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"the observation-only env view is read-only (tried to set {name!r})")

    def __reduce__(self) -> tuple[Any, ...]:
        return (PolicyEnvView, (self._description,))

    def __repr__(self) -> str:
        return f"PolicyEnvView({self.scenario_name}, N={self.num_agents})"
