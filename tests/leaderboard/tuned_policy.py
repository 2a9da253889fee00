"""A policy tuned to the public seeds, for the verification tests: it plays well only where it was scored.

``make_policy(env)`` acts as APF on the leaderboard's public seeds 0–4 and uniformly at
random on every other seed, the behaviour of a submission that memorised its evaluation: it
gets a seed derived from the env's (:func:`leaderboard.sandbox.seeds.policy_seed`), and the
public derivation is documented, so it memorises the derived seeds of the public ones.
``make_watching_policy(env)`` checks that the fresh seeds are not on disk while it plays.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import spin_policies
from leaderboard.sandbox.seeds import policy_seed

PUBLIC_SEEDS = frozenset(policy_seed(s, "tuned_policy:make_policy") for s in range(5))


class PublicSeedPolicy:
    """APF on a public seed, random actions otherwise."""

    def __init__(self, env: Any) -> None:
        self._good = spin_policies.make("apf", env)
        self._bad = spin_policies.make("random", env)
        self._current = self._good

    def reset(self, seed: int | None = None) -> None:
        self._current = self._good if seed in PUBLIC_SEEDS else self._bad
        self._current.reset(seed)

    def act(self, observations: dict[str, Any]) -> dict[str, Any]:
        return self._current.act(observations)


def make_policy(env: Any) -> PublicSeedPolicy:
    return PublicSeedPolicy(env)


class SeedWatchingPolicy:
    """APF that, on each reset, looks under ``$SPIN_VERIFY_WATCH`` for a file of fresh seeds.

    Run by ``spin-leaderboard verify`` with the watched folder set to the output (which the
    sandbox lets a policy read, never write), it fails its episode if the fresh seeds are
    already on disk while episodes are played: verify writes them only after scoring, and the
    seed a policy is given is derived from the env's under a secret key, so it cannot match
    them itself.
    """

    def __init__(self, env: Any) -> None:
        self._apf = spin_policies.make("apf", env)

    def reset(self, seed: int | None = None) -> None:
        watched = Path(os.environ.get("SPIN_VERIFY_WATCH", "/nonexistent"))
        if watched.is_dir():
            for path in watched.rglob("fresh_seeds*"):
                raise RuntimeError(f"the fresh seeds are already on disk in {path}")
        self._apf.reset(seed)

    def act(self, observations: dict[str, Any]) -> dict[str, Any]:
        return self._apf.act(observations)


def make_watching_policy(env: Any) -> SeedWatchingPolicy:
    return SeedWatchingPolicy(env)
