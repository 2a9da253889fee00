"""Turning a policy name into a policy: built-in names and third-party ``module:factory``.

A third-party policy is any importable callable ``factory(env) -> policy`` whose result
obeys the protocol of :class:`spin_policies.Policy` (``reset(seed)``, ``act(obs_dict)``,
optionally ``behaviour_distribution()``). It is named on the command line as
``package.module:factory`` (an attribute path such as ``module:Class.from_env`` works too);
the current directory is put on ``sys.path`` by the CLI so that a local file is importable.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

import spin_policies

__all__ = ["PolicyError", "build_policy", "display_name", "is_third_party", "load_factory", "validate_policy_name"]

#: How the paper (and the tables) name the built-in policies.
DISPLAY_NAMES: dict[str, str] = {
    "spin": "SPIN",
    "apf": "APF",
    "cbba": "CBBA",
    "cbba_local": "CBBA-local",
    "lloyd": "Lloyd",
    "random": "Random",
    "mappo": "MAPPO",
}


class PolicyError(ValueError):
    """A policy could not be built, or broke the protocol (for example, actions outside the space)."""


def is_third_party(name: str) -> bool:
    """Whether ``name`` is a ``module:factory`` reference rather than a built-in name."""
    return ":" in name


def display_name(name: str, coupling: str | None = None, variant: str | None = None) -> str:
    """The table label of a policy: ``SPIN``, ``SPIN (interference)``, ``mypkg:make``…"""
    label = DISPLAY_NAMES.get(name, name)
    extras = [x for x in (coupling if coupling not in (None, "product") else None, variant) if x]
    return f"{label} ({', '.join(extras)})" if extras else label


def validate_policy_name(name: str) -> str:
    """Accept a built-in name or a syntactically valid ``module:factory``.

    Raises:
        ValueError: naming the valid built-in policies.
    """
    if is_third_party(name):
        module, _, attr = name.partition(":")
        if not module or not attr or ":" in attr:
            raise ValueError(f"policy {name!r} is invalid: a third-party policy is written 'module:factory'")
        return name
    if name not in spin_policies.POLICIES:
        raise ValueError(
            f"unknown policy {name!r}: expected one of {sorted(spin_policies.POLICIES)} or 'module:factory'"
        )
    return name


def load_factory(name: str) -> Callable[[Any], Any]:
    """Import the factory named ``module:attr[.attr…]``.

    Raises:
        PolicyError: if the module or attribute cannot be imported, or is not callable.
    """
    module_name, _, attr_path = name.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except Exception as err:  # any import-time failure of user code is the user's to see
        raise PolicyError(f"cannot import the module of policy {name!r}: {type(err).__name__}: {err}") from err
    for part in attr_path.split("."):
        if not hasattr(obj, part):
            raise PolicyError(f"policy {name!r}: module {module_name!r} has no attribute {attr_path!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise PolicyError(f"policy {name!r}: {attr_path!r} is a {type(obj).__name__}, not a factory(env) -> policy")
    return obj


def _check_protocol(policy: Any, who: str) -> Any:
    missing = [m for m in ("reset", "act") if not callable(getattr(policy, m, None))]
    if missing:
        raise PolicyError(f"policy {who!r} built a {type(policy).__name__} without {missing}: see spin_policies.Policy")
    return policy


def build_policy(policy: str | Callable[[Any], Any], env: Any, options: Mapping[str, Any] | None = None) -> Any:
    """Build a policy for ``env``.

    Args:
        policy: A built-in name, ``"module:factory"`` or a factory callable.
        env: The env the policy will act in.
        options: Config overrides (built-in policies only).

    Raises:
        PolicyError: if it cannot be imported or built, or does not obey the protocol.
    """
    options = dict(options or {})
    if isinstance(policy, str) and not is_third_party(policy):
        validate_policy_name(policy)
        try:
            return spin_policies.make(policy, env, **options)
        except Exception as err:
            raise PolicyError(f"cannot build policy {policy!r}: {type(err).__name__}: {err}") from err
    if options:
        raise PolicyError(f"options {sorted(options)} apply to built-in policies only, not to {policy!r}")
    who = policy if isinstance(policy, str) else getattr(policy, "__qualname__", repr(policy))
    factory = load_factory(policy) if isinstance(policy, str) else policy
    try:
        built = factory(env)
    except Exception as err:
        raise PolicyError(f"policy factory {who!r} failed: {type(err).__name__}: {err}") from err
    return _check_protocol(built, who)
