"""spin_policies: SPIN and the classical baselines as drop-in policies with one protocol.

``spin_policies.make(name, env, **overrides)`` builds a policy for an env; the
overrides are fields of the policy's frozen config dataclass. ``"mappo"`` loads a
trained checkpoint through ``mappo_training`` (torch is imported only then).
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol

from spin_policies.base import JointView, Policy, PolicyContext, joint_view

#: name -> (module, class); imported lazily so that optional parts cost nothing.
POLICIES: dict[str, tuple[str, str]] = {
    "spin": ("spin_policies.spin", "SpinPolicy"),
    "apf": ("spin_policies.apf", "ApfPolicy"),
    "cbba": ("spin_policies.cbba", "CbbaPolicy"),
    "cbba_local": ("spin_policies.cbba", "LocalCbbaPolicy"),
    "lloyd": ("spin_policies.lloyd", "LloydPolicy"),
    "random": ("spin_policies.random_policy", "RandomPolicy"),
    "mappo": ("mappo_training.policy", "MappoPolicy"),
}


class PolicyClass(Protocol):
    """A registered policy class. Constructors differ (MAPPO takes a checkpoint); ``for_env`` is common."""

    def for_env(self, env: Any, **overrides: Any) -> Policy:
        """Build the policy for ``env``; ``overrides`` are fields of its config dataclass."""


def policy_class(name: str) -> PolicyClass:
    """The class registered under ``name``."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}: expected one of {sorted(POLICIES)}")
    module, cls = POLICIES[name]
    return getattr(importlib.import_module(module), cls)


def make(name: str, env: Any, **overrides: Any) -> Policy:
    """Build the policy ``name`` for ``env``.

    Args:
        name: One of :data:`POLICIES`.
        env: A spin_envs env (parallel, wrapped, or the Gymnasium view).
        **overrides: Fields of the policy's config dataclass.
    """
    return policy_class(name).for_env(env, **overrides)


def __getattr__(name: str) -> Any:
    # SpinPolicy, ApfPolicy, … are importable from the package without importing
    # every module (and torch) up front.
    for module, cls in POLICIES.values():
        if cls == name and not module.startswith("mappo"):
            return getattr(importlib.import_module(module), cls)
    raise AttributeError(f"module 'spin_policies' has no attribute {name!r}")


__all__ = ["POLICIES", "JointView", "Policy", "PolicyClass", "PolicyContext", "joint_view", "make", "policy_class"]
