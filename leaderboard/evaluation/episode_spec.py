"""``EpisodeSpec``: everything that determines one leaderboard episode, and its identity in the store."""

from __future__ import annotations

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
    seed_key: bytes = field(default=PUBLIC_KEY, repr=False)

    def __post_init__(self) -> None:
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
            "variant": self.variant,
            "starts": None if self.start is None else self.start.source,
            "arena_size": self.arena(),
        }

    def arena(self) -> float:
        """The arena side this episode runs in."""
        if self.arena_size is not None:
            return float(self.arena_size)
        options = dict(self.env_options)
        return float(options["arena_size"]) if "arena_size" in options else default_arena_size(self.scenario)

    def make_env(self) -> Any:
        """The (possibly stress-wrapped) parallel env of this episode."""
        options = dict(self.env_options)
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
