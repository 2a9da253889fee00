"""The policy protocol and the one place that turns joint observations into arrays.

Every controller acts on the joint observation dict that the env hands its agents,
never on env internals, so the stress wrappers degrade every controller alike.
The broadcast own positions of all agents (``obs[agent][0:2]``) are the paper's
"shared relative-coordinate state arrays"; targets are read per agent from its own
relative target entries.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from functools import lru_cache
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

import spin_envs
from spin_envs.config import WorldConfig
from spin_envs.core import obs_dim, observation_layout
from spin_envs.scenarios.base import Scenario
from spin_policies.targets import consensus

T = TypeVar("T")

FloatArray = NDArray[np.float64]

#: Behaviour order used by SPIN and the baselines' distributions.
BEHAVIOURS = ("N", "S", "E", "W", "pin")


@runtime_checkable
class Policy(Protocol):
    """What the evaluator needs from a controller.

    ``behaviour_distribution()`` is optional: if present it returns the ``(N, 5)``
    distribution over ``[N, S, E, W, pin]`` behind the last ``act`` call, used for the
    policy-entropy metric.
    """

    def reset(self, seed: int | None = None) -> None:
        """Forget episode state (and reseed, for stochastic policies)."""

    def act(self, observations: dict[str, NDArray[np.float32]]) -> dict[str, NDArray[np.float32]]:
        """Joint observation dict → joint action dict ``{agent: (5,) float32 in [0, 1]}``."""


@dataclass(frozen=True)
class PolicyContext:
    """What a policy may know about the env besides observations: its config.

    Attributes:
        scenario: Short name of a registered scenario (``spin_envs.scenario_names()``).
        n_agents: Number of agents ``N``.
        n_targets: Number of target points ``M`` in an observation.
        k_max: Peer slots per observation.
        arena_size: Arena side ``L``.
        sense_radius: Sensing radius.
        agents: Agent names in index order.
        config: The env's config; ``None`` (a context written by hand) stands for the
            scenario's defaults at these sizes (see :attr:`world_config`).
    """

    scenario: str
    n_agents: int
    n_targets: int
    k_max: int
    arena_size: float
    sense_radius: float
    agents: tuple[str, ...]
    config: WorldConfig | None = field(default=None, repr=False)

    @classmethod
    def from_env(cls, env: Any) -> PolicyContext:
        """Read the context from a spin_envs env (parallel, wrapped or Gymnasium view)."""
        base = getattr(env, "unwrapped", env)
        if not hasattr(base, "scenario_name"):
            base = getattr(getattr(base, "parallel_env", None), "unwrapped", base)
        if not hasattr(base, "scenario_name"):
            raise TypeError(f"expected a spin_envs environment, got {type(env).__name__}")
        cfg = base.config
        return cls(
            scenario=base.scenario_name,
            n_agents=cfg.n_agents,
            n_targets=base.n_targets,
            k_max=cfg.k_max,
            arena_size=float(cfg.arena_size),
            sense_radius=float(cfg.sense_radius),
            agents=tuple(base.possible_agents),
            config=cfg,
        )

    @property
    def obs_dim(self) -> int:
        return obs_dim(self.n_targets, self.k_max)

    @property
    def scale(self) -> float:
        """``L / 100``: scenario coordinates scale with the arena."""
        return self.arena_size / 100.0

    @property
    def task(self) -> Scenario:
        """The scenario object: what its targets are (``target_kind``), its goal points."""
        return resolve_scenario(self.scenario)

    @property
    def world_config(self) -> WorldConfig:
        """The env's config, or the scenario's defaults at this context's sizes."""
        if self.config is not None:
            return self.config
        return self.task.config_cls(
            n_agents=self.n_agents, arena_size=self.arena_size, sense_radius=self.sense_radius, k_max=self.k_max
        )


@dataclass(frozen=True)
class JointView:
    """Stacked arrays read from one joint observation dict.

    Attributes:
        positions: ``(N, 2)`` broadcast own positions.
        velocities: ``(N, 2)`` own velocities.
        targets: ``(N, M, 2)`` each agent's absolute estimate of every target.
        peers: ``(N, k, 2)`` relative peer positions (zero where empty).
        peer_mask: ``(N, k)`` bool.
    """

    positions: FloatArray
    velocities: FloatArray
    targets: FloatArray
    peers: FloatArray
    peer_mask: NDArray[np.bool_]

    def consensus_targets(self) -> FloatArray:
        """``(M, 2)`` targets as the median of the agents' estimates (robust to noise)."""
        return consensus(self.targets)


def stack_observations(observations: dict[str, Any], ctx: PolicyContext) -> NDArray[np.float64]:
    """Validate a joint observation dict and stack it to ``(N, obs_dim)`` float64.

    Raises:
        ValueError: naming missing or unknown agents, or a wrong observation size.
    """
    if not isinstance(observations, dict):
        raise ValueError(f"observations must be a dict keyed by agent, got {type(observations).__name__}")
    if observations.keys() != set(ctx.agents):
        missing = [a for a in ctx.agents if a not in observations]
        unknown = sorted(map(str, observations.keys() - set(ctx.agents)))
        raise ValueError(
            f"observations do not match this policy's {ctx.n_agents} agents ({ctx.scenario}): "
            f"missing {missing[:10]}{'…' if len(missing) > 10 else ''}, unknown {unknown[:10]}"
        )
    try:
        obs = np.stack([np.asarray(observations[a], dtype=np.float64) for a in ctx.agents])
    except ValueError as err:
        raise ValueError(f"observations have inconsistent shapes: expected ({ctx.obs_dim},) each") from err
    if obs.shape != (ctx.n_agents, ctx.obs_dim):
        raise ValueError(
            f"observations have size {obs.shape[1:]}: this policy was built for {ctx.scenario} with "
            f"{ctx.n_targets} targets and k_max={ctx.k_max} (size {ctx.obs_dim})"
        )
    return obs


def checked_observations(obs: Any, ctx: PolicyContext, dtype: type = np.float64) -> NDArray[Any]:
    """Stacked observations ``(N, obs_dim)`` as ``dtype``, checked for this policy's shape and finite.

    Raises:
        ValueError: naming the shape expected, or the agent and entry that is NaN or inf.
    """
    stacked: NDArray[Any] = np.asarray(obs, dtype=dtype)
    if stacked.shape != (ctx.n_agents, ctx.obs_dim):
        raise ValueError(
            f"observations have shape {stacked.shape}: this policy was built for {ctx.scenario} "
            f"with N={ctx.n_agents} (expected ({ctx.n_agents}, {ctx.obs_dim}))"
        )
    # One sum finds NaN and inf (and, rarely, an overflow, which the exact check clears).
    if not math.isfinite(stacked.sum()) and not np.isfinite(stacked).all():
        row, col = np.argwhere(~np.isfinite(stacked))[0]
        raise ValueError(
            f"observation of {ctx.agents[row]} has {stacked[row, col]} at entry {col}: "
            "expected finite values (the envs never emit NaN or inf)"
        )
    return stacked


def joint_view(observations: dict[str, Any], ctx: PolicyContext) -> JointView:
    """Parse a joint observation dict into a :class:`JointView`."""
    return view_from_array(stack_observations(observations, ctx), ctx)


@lru_cache(maxsize=16)
def _layout(n_targets: int, k_max: int) -> dict[str, slice]:
    """:func:`observation_layout`, computed once per layout (read, never written: it is shared)."""
    return observation_layout(n_targets, k_max)


def view_from_array(obs: NDArray[np.float64], ctx: PolicyContext) -> JointView:
    """Parse stacked observations ``(N, obs_dim)`` into a :class:`JointView`."""
    lay = _layout(ctx.n_targets, ctx.k_max)
    pos = obs[:, lay["position"]]
    n = ctx.n_agents
    return JointView(
        positions=pos,
        velocities=obs[:, lay["velocity"]],
        targets=obs[:, lay["targets"]].reshape(n, ctx.n_targets, 2) + pos[:, None, :],
        peers=obs[:, lay["peers"]].reshape(n, ctx.k_max, 2),
        peer_mask=obs[:, lay["peer_mask"]] > 0.5,
    )


def to_action_dict(actions: NDArray[np.floating], ctx: PolicyContext) -> dict[str, NDArray[np.float32]]:
    """``(N, 5)`` actions → ``{agent: (5,) float32}``, clipped into ``[0, 1]``."""
    a = np.clip(np.asarray(actions, dtype=np.float32), 0.0, 1.0)
    return dict(zip(ctx.agents, a, strict=True))


def distribution_to_action(p: FloatArray) -> FloatArray:
    """Behaviour distribution ``(N, 5)`` over ``[N, S, E, W, pin]`` → env action ``[pin, W, E, S, N]``."""
    return p[:, [4, 3, 2, 1, 0]]


def direction_weights(u: FloatArray) -> FloatArray:
    """``dir(u) = [u_y⁺, u_y⁻, u_x⁺, u_x⁻] / Σ`` ``(N, 4)``; uniform 0.25 where the sum ≤ 1e−12."""
    w = np.empty((len(u), 4))
    yx = u[:, ::-1]  # columns [u_y, u_x]
    w[:, 0::2] = np.maximum(yx, 0.0)  # u_y⁺, u_x⁺
    w[:, 1::2] = np.maximum(-yx, 0.0)  # u_y⁻, u_x⁻
    total = w.sum(axis=1, keepdims=True)
    return np.where(total > 1e-12, w / np.where(total > 1e-12, total, 1.0), 0.25)


def control_to_distribution(u: FloatArray, pin: float) -> FloatArray:
    """The baselines' map ``u → P = [(1 − pin)·dir(u), pin]`` ``(N, 5)`` (docs/baselines.md)."""
    return np.concatenate([(1.0 - pin) * direction_weights(u), np.full((len(u), 1), pin)], axis=1)


def boundary_field(x: FloatArray, arena_size: float, margin: float) -> FloatArray:
    """Soft inward wall field ``B`` ``(N, 2)``: ``+6((m − x)/m)²`` within ``m`` of the wall at 0, mirrored."""
    near = np.clip((margin - x) / margin, 0.0, None)
    far = np.clip((margin - (arena_size - x)) / margin, 0.0, None)
    return 6.0 * (near**2 - far**2)


def pairwise(positions: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Differences ``x_i − x_j`` ``(N, N, 2)`` and distances ``(N, N)`` (dense; small N)."""
    diff = positions[:, None, :] - positions[None, :, :]
    return diff, np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def resolve_scenario(scenario: str) -> Scenario:
    """The registered scenario object of a short name or id.

    Raises:
        ValueError: naming ``scenario`` and the registered names.
    """
    try:
        return spin_envs.get_scenario(scenario)
    except (KeyError, ValueError, TypeError):
        raise ValueError(
            f"scenario={scenario!r} is invalid: expected one of {spin_envs.scenario_names()} or a registered id"
        ) from None


def per_scenario(constants: Mapping[str, T], scenario: Scenario, owner: str) -> T:
    """A policy constant that the paper gives per scenario, from the policy's table of them.

    ``constants`` maps a scenario name to its constant (``ApfConfig.by_scenario()``,
    ``LloydConfig.sigmas()``). A scenario without its own entry (one registered by a user)
    takes the entry of the built-in scenario whose targets are of the same kind
    (``Scenario.target_kind``: Tracking's for ``"target"``, MultiGoal's for ``"goal"``,
    Coverage's for ``"anchor"``).

    Args:
        constants: Scenario name -> constant, in the config's field order.
        scenario: The scenario to serve.
        owner: The config's name, for the error.

    Raises:
        ValueError: if neither the scenario nor a scenario of its target kind has an entry.
    """
    if scenario.name in constants:
        return constants[scenario.name]
    registered = spin_envs.scenario_names()
    for name, value in constants.items():
        if name in registered and spin_envs.get_scenario(name).target_kind == scenario.target_kind:
            return value
    raise ValueError(
        f"{owner} has no constants for scenario {scenario.name!r} "
        f"(target_kind={scenario.target_kind!r}) nor for a scenario of that target kind"
    )


class BasePolicy:
    """Shared plumbing: construction from an env, validation, the last distribution.

    Subclasses set ``config_cls`` (a frozen dataclass) and implement
    :meth:`_act`, which maps a :class:`JointView` to ``(actions (N, 5), distribution (N, 5))``.

    Args:
        context: What the policy knows of the env (scenario, N, sizes).
        config: The policy's config; ``None`` takes the defaults.
    """

    config_cls: type = object

    def __init__(self, context: PolicyContext, config: Any = None) -> None:
        self.task = resolve_scenario(context.scenario)
        self.context = context
        self._world: WorldConfig | None = None
        self.config = config if config is not None else self.config_cls()
        if not isinstance(self.config, self.config_cls):
            raise TypeError(f"config must be a {self.config_cls.__name__}, got {type(self.config).__name__}")
        self._distribution: FloatArray | None = None

    @classmethod
    def for_env(cls, env: Any, **overrides: Any) -> BasePolicy:
        """Build the policy for ``env``; ``overrides`` are config fields (an unknown one is an error)."""
        names = [f.name for f in fields(cls.config_cls)]
        unknown = sorted(set(overrides) - set(names))
        if unknown:
            raise TypeError(f"unknown option(s) {unknown} for {cls.config_cls.__name__}; valid options: {names}")
        return cls(PolicyContext.from_env(env), cls.config_cls(**overrides))

    def reset(self, seed: int | None = None) -> None:
        """Forget the last distribution; subclasses reset their episode state too."""
        self._distribution = None

    def act(self, observations: dict[str, Any]) -> dict[str, NDArray[np.float32]]:
        """Joint observation dict → joint action dict (see :class:`Policy`)."""
        actions = self.act_array(stack_observations(observations, self.context))
        return to_action_dict(actions, self.context)

    def act_array(self, obs: NDArray[np.floating]) -> FloatArray:
        """Stacked observations ``(N, obs_dim)`` → actions ``(N, 5)`` in ``[0, 1]``."""
        stacked = checked_observations(obs, self.context, np.float64)
        actions, self._distribution = self._act(view_from_array(stacked, self.context))
        return np.asarray(actions).clip(0.0, 1.0)  # the method: half the cost of np.clip at (N, 5)

    def behaviour_distribution(self) -> FloatArray | None:
        """``(N, 5)`` distribution over ``[N, S, E, W, pin]`` behind the last action."""
        return self._distribution

    def goal_points(self, view: JointView) -> FloatArray:
        """Each agent's estimates of the points to head for ``(N, G, 2)``: the scenario's
        ``goal_points`` of the agent's own target estimates (the targets themselves for the
        built-in scenarios)."""
        if self._world is None:
            self._world = self.context.world_config
        return self.task.goal_points(view.targets, self._world)

    def _act(self, view: JointView) -> tuple[FloatArray, FloatArray]:
        raise NotImplementedError
