"""The seed a policy's ``reset`` gets: derived from the episode's seed, never the episode's seed itself.

The env's seed decides the whole episode (the start, the targets' paths, the observation
noise and dropout), and a policy's view carries the scenario's config, so a policy handed
the env's seed could rebuild the episode with ``spin_envs.make`` and act on the true state.
It gets instead

    ``policy_seed = int.from_bytes(blake2b(f"{env_seed}/{policy}", key=KEY, digest_size=8)) >> 1``

(63 bits, so that every seeding API takes it). For public runs ``KEY`` is
:data:`PUBLIC_KEY`, so anyone can reproduce a public episode, the policy included; the
attacker can compute it too, which is why a public seed is only worth what ``verify`` says:
``verify`` draws secret env seeds *and* a secret key (:func:`secret_key`), written out only
after every fresh episode is scored, so that neither the env's seed nor anything derived
from it with a known key ever reaches the policy there.
"""

from __future__ import annotations

import hashlib
import secrets

__all__ = ["KEY_BYTES", "PUBLIC_KEY", "policy_seed", "secret_key"]

#: The key of every public run's derivation (documented in docs/leaderboard.md).
PUBLIC_KEY = b"spin-bench public policy seed"
#: Length of a secret key (and the most blake2b takes is 64).
KEY_BYTES = 32


def policy_seed(env_seed: int, policy: str, key: bytes = PUBLIC_KEY) -> int:
    """The seed ``policy.reset`` gets in the episode of ``env_seed`` (see the module docstring).

    Args:
        env_seed: The episode's seed (``EpisodeSpec.seed``).
        policy: The policy's name as in its records (``apf``, ``module:factory``).
        key: :data:`PUBLIC_KEY`, or a key from :func:`secret_key`.

    Raises:
        ValueError: if ``key`` is empty or longer than 64 bytes.
    """
    if not 1 <= len(key) <= 64:
        raise ValueError(f"key of {len(key)} bytes is invalid: expected 1 to 64 bytes")
    digest = hashlib.blake2b(f"{int(env_seed)}/{policy}".encode(), key=key, digest_size=8).digest()
    return int.from_bytes(digest, "big") >> 1


def secret_key() -> bytes:
    """A fresh key from the operating system's randomness, for episodes a policy must not replay."""
    return secrets.token_bytes(KEY_BYTES)
