"""The one registry: every id maps to its env class; PettingZoo and Gymnasium ids come from it.

``spin_envs.register(id, scenario, **defaults)`` adds a scenario (a built-in or a user's)
under an id: ``spin_envs.make(id)`` then gives its PettingZoo env, ``spin_envs.make_vec(id,
num_envs=E)`` and ``gymnasium.make_vec(id, num_envs=E, vectorization_mode="vector_entry_point")``
its batched Gymnasium vector env, and ``gymnasium.make(id)`` its centralised single-agent view.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium
import pettingzoo

from spin_envs.config import did_you_mean
from spin_envs.env import SwarmEnv, build_config
from spin_envs.scenarios.base import Scenario
from spin_envs.scenarios.coverage import CoverageEnv
from spin_envs.scenarios.multigoal import MultiGoalEnv
from spin_envs.scenarios.tracking import TrackingEnv


@dataclass(frozen=True)
class EnvEntry:
    """One registered scenario.

    Attributes:
        env_cls: The parallel env class (its ``scenario`` attribute is the scenario object).
        summary: One line for :func:`pprint_registry`.
        defaults: Config overrides applied before the caller's (``register(id, s, n_agents=25)``).
    """

    env_cls: type[SwarmEnv]
    summary: str
    defaults: dict[str, Any] = field(default_factory=dict)


def _summary(scenario: Scenario[Any]) -> str:
    metric = scenario.metric
    better = "higher" if metric.higher_is_better else "lower"
    first = (type(scenario).__doc__ or scenario.name).strip().splitlines()[0].rstrip(".")
    return f"{first}; metric: {metric.description} ({better} is better)"


REGISTRY: dict[str, EnvEntry] = {
    "spin/Tracking-v0": EnvEntry(TrackingEnv, "follow one target on an oscillatory path; metric: mean distance (lower is better)"),
    "spin/Coverage-v0": EnvEntry(CoverageEnv, "disperse over the arena (the paper's Dispersion); metric: spatial entropy (higher is better)"),
    "spin/MultiGoal-v0": EnvEntry(MultiGoalEnv, "split over 3 goals; metric: mean distance to the nearest goal (lower is better)"),
}  # fmt: skip

#: Short scenario names (as used by policies and the leaderboard) to ids.
SCENARIO_IDS: dict[str, str] = {entry.env_cls.scenario.name: env_id for env_id, entry in REGISTRY.items()}


def register(
    env_id: str, scenario: Scenario[Any] | type[Scenario[Any]], *, summary: str | None = None, **defaults: Any
) -> None:
    """Register a scenario under ``env_id`` with PettingZoo, Gymnasium and :func:`make`.

    Args:
        env_id: A new id, conventionally ``"namespace/Name-v0"``.
        scenario: A :class:`~spin_envs.scenarios.base.Scenario` (instance or class) with a
            unique ``name``.
        summary: One line for :func:`pprint_registry` (default: from the scenario's docstring).
        **defaults: Config fields of the scenario's ``config_cls`` to use as this id's defaults.

    Raises:
        ValueError: if the id or the scenario name is taken, or a default is invalid.
        TypeError: if ``scenario`` is not a Scenario, or a default is not a config field.
    """
    if not isinstance(env_id, str) or not env_id:
        raise ValueError(f"env_id={env_id!r} is invalid: expected a non-empty string such as 'my/Scenario-v0'")
    if env_id in REGISTRY:
        raise ValueError(f"env_id={env_id!r} is already registered")
    obj = scenario() if isinstance(scenario, type) else scenario
    if not isinstance(obj, Scenario):
        raise TypeError(f"scenario must be a spin_envs Scenario, got {type(obj).__name__}")
    for attr in ("name", "config_cls", "metric"):
        if not hasattr(obj, attr):
            raise TypeError(
                f"scenario {type(obj).__name__} has no {attr!r}: see docs/envs.md, writing your own scenario"
            )
    if obj.name in SCENARIO_IDS:
        raise ValueError(f"scenario name {obj.name!r} is already registered as {SCENARIO_IDS[obj.name]!r}")
    build_config(obj.config_cls, None, defaults)  # validates the defaults now, not at make()
    cls_name = "".join(part.capitalize() for part in obj.name.split("_")) + "Env"
    doc = f"    # {obj.metric.label} (`{env_id}`)\n\n    " + (type(obj).__doc__ or "")
    env_cls = type(
        cls_name, (SwarmEnv,), {"__doc__": doc, "scenario": obj, "metadata": {**SwarmEnv.metadata, "name": env_id}}
    )
    REGISTRY[env_id] = EnvEntry(env_cls, summary or _summary(obj), dict(defaults))
    SCENARIO_IDS[obj.name] = env_id
    register_all()


def deregister(env_id: str) -> None:
    """Remove a registered id from :func:`make`, PettingZoo and Gymnasium (for tests and notebooks).

    Raises:
        ValueError: if ``env_id`` is not registered.
    """
    if env_id not in REGISTRY:
        raise ValueError(f"env_id={env_id!r} is not registered")
    name = REGISTRY.pop(env_id).env_cls.scenario.name
    SCENARIO_IDS.pop(name, None)
    gymnasium.registry.pop(env_id, None)
    pz_registry = getattr(pettingzoo, "parallel_registry", None)
    if pz_registry is not None and env_id in pz_registry:
        del pz_registry[env_id]


def get_scenario(env_id: str) -> Scenario[Any]:
    """The scenario object of a registered id or short scenario name (``"tracking"``)."""
    return REGISTRY[resolve_id(env_id)].env_cls.scenario


def scenario_names() -> list[str]:
    """Short names of every registered scenario, in registration order."""
    return list(SCENARIO_IDS)


def resolve_id(env_id: str) -> str:
    """Accept a registered id or a short scenario name (``"tracking"``); return the id.

    Raises:
        ValueError: for an unknown name, with the closest registered ones.
    """
    if env_id in REGISTRY:
        return env_id
    if env_id in SCENARIO_IDS:
        return SCENARIO_IDS[env_id]
    known = [*REGISTRY, *SCENARIO_IDS]
    raise ValueError(
        f"unknown env id {env_id!r}: expected one of {sorted(REGISTRY)} or {sorted(SCENARIO_IDS)}."
        + did_you_mean(env_id, known)
    )


def make(
    env_id: str,
    *,
    noise_sigma: float = 0.0,
    dropout_rate: float = 0.0,
    render_mode: str | None = None,
    **overrides: Any,
) -> Any:
    """Create a parallel env by id.

    Args:
        env_id: A registered id (see :func:`pprint_registry`) or a short scenario name.
        noise_sigma: If > 0, wrap in :class:`~spin_envs.wrappers.GaussianObservationNoise`.
        dropout_rate: If > 0, wrap in :class:`~spin_envs.wrappers.CoordinateDropout`
            (applied after the noise).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        **overrides: Fields of the scenario's config dataclass; a misspelled one is an error.

    Returns:
        A ``pettingzoo.ParallelEnv``.
    """
    from spin_envs.wrappers import CoordinateDropout, GaussianObservationNoise, stress_layers

    entry = REGISTRY[resolve_id(env_id)]
    layers = stress_layers(noise_sigma, dropout_rate)
    env: Any = entry.env_cls(render_mode=render_mode, **{**entry.defaults, **overrides})
    for layer in layers:
        env = (
            GaussianObservationNoise(env, layer.level) if layer.kind == "noise" else CoordinateDropout(env, layer.level)
        )
    return env


def make_centralized(env_id: str, **kwargs: Any) -> Any:
    """Gymnasium entry point: a :class:`~spin_envs.gym_view.CentralizedSwarmEnv` over :func:`make`."""
    from spin_envs.gym_view import CentralizedSwarmEnv

    return CentralizedSwarmEnv(make(env_id, **kwargs))


def default_config(env_id: str) -> Any:
    """The config an id starts from: the scenario's defaults with the id's registered overrides."""
    entry = REGISTRY[resolve_id(env_id)]
    return build_config(entry.env_cls.scenario.config_cls, None, entry.defaults)


def pprint_registry() -> None:
    """Print the registered ids with their one-line summaries and default configs."""
    for env_id, entry in REGISTRY.items():
        cfg = default_config(env_id)
        print(f"{env_id:<20} {entry.summary}")
        print(f"{'':<20} n_agents={cfg.n_agents} arena_size={cfg.arena_size} max_cycles={cfg.max_cycles}")


def register_all() -> None:
    """Register every id with PettingZoo's parallel registry (where it has one) and with Gymnasium."""
    # PettingZoo's registry arrived in 1.28; older releases still get spin_envs.make.
    pz_registry = getattr(pettingzoo, "parallel_registry", None)
    for env_id in REGISTRY:
        if pz_registry is not None and env_id not in pz_registry:
            pettingzoo.register(
                "parallel", env_id, entry_point="spin_envs.registry:_parallel_entry", kwargs={"env_id": env_id}
            )
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="spin_envs.registry:make_centralized",
                vector_entry_point="spin_envs.vector:make_vec",
                kwargs={"env_id": env_id},
            )


def _parallel_entry(env_id: str, **kwargs: Any) -> Any:
    return make(env_id, **kwargs)
