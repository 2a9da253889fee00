"""``EpisodeSpec``: everything that determines one leaderboard episode, and its identity in the store."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import spin_envs
from leaderboard.evaluation.arena import default_arena_size
from leaderboard.evaluation.scenarios import resolve
from leaderboard.evaluation.starts import RecordedStart
from leaderboard.sandbox.seeds import PUBLIC_KEY


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that determines one episode (picklable, hashable).

    Attributes:
        scenario: A registered scenario name or id (``spin_envs.scenario_names()``).
        policy: A built-in name (``spin_policies.POLICIES``) or ``"module:factory"``.
        n_agents: Swarm size ``N``.
        seed: Seeds the env's reset and its stress wrappers; the policy's ``reset`` gets a seed
            derived from it (:func:`leaderboard.sandbox.seeds.policy_seed`).
        steps: Horizon ``T``.
        noise_sigma: Gaussian observation noise (0: none).
        dropout_rate: Coordinate dropout rate (0: none).
        coupling: SPIN's coupling mode; ``None`` for every other policy.
        variant: A label for non-default options (part of the episode's identity); derived
            from ``env_options`` when they are given without one.
        policy_options: Config overrides for a built-in policy, as sorted ``(name, value)``.
        env_options: Config overrides for the env, as sorted ``(name, value)``.
        start: A recorded start to replay (:mod:`leaderboard.evaluation.starts`) instead of the seeded
            one; ``seed`` is then its trial index and still seeds the stress (and the policy's seed).
        arena_size: The arena side ``L`` (:mod:`leaderboard.evaluation.arena`); ``None``: the one in
            ``env_options``, else the scenario's default. Part of the key, always as a number.
        faults: Fault levels of the env (``spin_envs.FaultConfig`` fields), as sorted
            ``(name, level)`` with every level above 0; ``()``: none, the plain episode. Part
            of the key through ``variant`` (:func:`fault_label`), so that an episode without
            faults keeps the key it always had.
        seed_key: The key of the policy's seed (:func:`leaderboard.sandbox.seeds.policy_seed`):
            the public one, or ``verify``'s secret one. Not part of the key, never printed.
    """

    scenario: str
    policy: str
    n_agents: int = 10
    seed: int = 0
    steps: int = 120
    noise_sigma: float = 0.0
    dropout_rate: float = 0.0
    coupling: str | None = None
    variant: str | None = None
    policy_options: tuple[tuple[str, Any], ...] = ()
    env_options: tuple[tuple[str, Any], ...] = ()
    start: RecordedStart | None = None
    arena_size: float | None = None
    faults: tuple[tuple[str, float], ...] = ()
    seed_key: bytes = field(default=PUBLIC_KEY, repr=False)

    def __post_init__(self) -> None:
        if self.faults:
            levels: dict[str, Any] = dict(self.faults)
            spin_envs.FaultConfig(**levels)  # a bad level names itself and its range
            if any(level == 0 for _, level in self.faults):
                raise ValueError(f"faults={self.faults!r} is invalid: expected levels above 0 (0 is the plain episode)")
        # Env overrides change the episode, so they must be part of its identity in the store.
        if self.env_options and self.variant is None:
            object.__setattr__(self, "variant", ",".join(f"{k}={v}" for k, v in sorted(self.env_options)))
        if self.start is not None:
            start = self.start
            where = f"recorded start {start.source}:{start.scenario}_trial{start.trial}"
            if resolve(self.scenario).name != start.scenario or self.seed != start.trial:
                raise ValueError(f"{where} cannot serve scenario={self.scenario!r}, seed={self.seed}")
            if self.n_agents != start.n_agents:
                raise ValueError(f"n_agents={self.n_agents} is invalid for {where}: expected {start.n_agents}")
            start.reset_options(self.steps)  # raises for a horizon beyond the recorded path

    def key_fields(self) -> dict[str, Any]:
        """The record's identity fields (see :data:`leaderboard.storage.store.KEY_FIELDS`)."""
        return {
            "scenario": self.scenario,
            "policy": self.policy,
            "n_agents": self.n_agents,
            "seed": self.seed,
            "steps": self.steps,
            "noise_sigma": float(self.noise_sigma),
            "dropout_rate": float(self.dropout_rate),
            "coupling": self.coupling,
            "variant": with_faults(self.variant, self.faults),
            "starts": None if self.start is None else self.start.source,
            "arena_size": self.arena(),
        } | ({"faults": dict(self.faults)} if self.faults else {})

    def arena(self) -> float:
        """The arena side this episode runs in."""
        if self.arena_size is not None:
            return float(self.arena_size)
        options = dict(self.env_options)
        return float(options["arena_size"]) if "arena_size" in options else default_arena_size(self.scenario)

    def make_env(self) -> Any:
        """The (possibly stress-wrapped) parallel env of this episode."""
        options: dict[str, Any] = dict(self.env_options) | dict(self.faults)
        if self.arena_size is not None:
            options["arena_size"] = float(self.arena_size)
        return spin_envs.make(
            self.scenario,
            noise_sigma=self.noise_sigma,
            dropout_rate=self.dropout_rate,
            n_agents=self.n_agents,
            max_cycles=self.steps,
            **options,
        )


def fault_label(faults: tuple[tuple[str, float], ...] | dict[str, float]) -> str:
    """The faults' part of a record's ``variant``: ``faults: attrition_rate=0.3``."""
    items = sorted(dict(faults).items())
    return "faults: " + ",".join(f"{name}={level:g}" for name, level in items)


def with_faults(variant: str | None, faults: tuple[tuple[str, float], ...]) -> str | None:
    """``variant`` with the faults' label appended (``variant`` itself without faults)."""
    if not faults:
        return variant
    return fault_label(faults) if variant is None else f"{variant}; {fault_label(faults)}"


def method_variant(record: Mapping[str, Any]) -> str | None:
    """A record's ``variant`` without its faults' part: the method's own options."""
    variant, faults = record.get("variant"), record.get("faults")
    if not isinstance(variant, str) or not variant:
        return None
    if not faults:
        return variant
    own = variant.removesuffix(fault_label(faults)).removesuffix("; ")
    return own or None
