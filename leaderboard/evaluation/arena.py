"""The arena a swarm runs in: the paper's density, or the paper's fixed arena.

The paper's default env holds ``N0 = 10`` agents in a ``100 × 100`` arena (every scenario
scales its coordinates with the arena side ``L``, :attr:`spin_envs.config.WorldConfig.scale`).
A study grows ``N`` in one of two ways:

- ``density="paper"``: the arena grows with the swarm, ``L = L0 · √(N / N0)`` (``L0`` the
  scenario's default side, 100), so every ``N`` has the default env's density (0.001 agents
  per unit²); Coverage's anchors, MultiGoal's goals and Tracking's path scale with ``L``;
- ``density="fixed"``: the scenario's default arena at every ``N`` (the paper's Table 2:
  ``N`` up to 100 in ``100 × 100``); about 290 agents fit its start-packing limit;
- an explicit ``arena_size``: that side for every ``N``.

The side an episode ran in is part of its key in ``results.jsonl`` (``arena_size``), so runs
at two densities never share records.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, Literal

from leaderboard.argtypes import arg_type, positive_float
from leaderboard.evaluation.scenarios import resolve
from spin_envs.config import MAX_START_PACKING

__all__ = [
    "DENSITIES", "PAPER_N", "Density", "arena_flags", "arena_size_for", "check_fits", "default_arena_size",
    "paper_arena_size",
]  # fmt: skip

Density = Literal["paper", "fixed"]
#: ``--density`` values.
DENSITIES: tuple[str, ...] = ("paper", "fixed")
#: The swarm size of the paper's default env, whose density ``density="paper"`` keeps.
PAPER_N = 10


def _default(scenario: str, name: str) -> float:
    config_cls = resolve(scenario).config_cls
    value: Any = next(f.default for f in fields(config_cls) if f.name == name)
    return float(value)


def default_arena_size(scenario: str) -> float:
    """The side of the scenario's default arena (100 for the built-in scenarios)."""
    return _default(scenario, "arena_size")


def paper_arena_size(n_agents: int, base: float = 100.0) -> float:
    """``L = base · √(N / 10)``: the side that gives ``N`` agents the paper's default density."""
    if isinstance(n_agents, bool) or not isinstance(n_agents, int) or n_agents < 1:
        raise ValueError(f"n_agents={n_agents!r} is invalid: expected an integer >= 1")
    return float(base * math.sqrt(n_agents / PAPER_N))


def arena_size_for(scenario: str, n_agents: int, density: str = "fixed", arena_size: float | None = None) -> float:
    """The arena side of ``n_agents`` agents in ``scenario``.

    Args:
        scenario: A registered scenario name or id.
        n_agents: Swarm size.
        density: ``"paper"`` (the side grows as ``√N``) or ``"fixed"`` (the scenario's default side).
        arena_size: An explicit side, which wins over ``density``.

    Raises:
        ValueError: for an unknown density or a side that is not a finite number > 0.
    """
    if arena_size is not None:
        if isinstance(arena_size, bool) or not isinstance(arena_size, (int, float)) or not 0 < arena_size < math.inf:
            raise ValueError(f"arena_size={arena_size!r} is invalid: expected a finite number > 0")
        return float(arena_size)
    if density not in DENSITIES:
        raise ValueError(f"density={density!r} is invalid: expected one of {list(DENSITIES)}")
    base = default_arena_size(scenario)
    return paper_arena_size(n_agents, base) if density == "paper" else base


def arena_flags(parser: Any, default: str = "fixed") -> None:
    """Add ``--density`` and ``--arena-size`` (one or the other) to an argparse parser or group."""
    arena = parser.add_mutually_exclusive_group()
    arena.add_argument(
        "--density",
        choices=DENSITIES,
        help="how the arena grows with N: fixed (the paper's 100 x 100 at every N; at most ~290 agents fit) or "
        "paper (side 100*sqrt(N/10), the density of the paper's N = 10 env; Coverage's anchors and "
        f"MultiGoal's goals scale with it) (default: {default}); recorded in every episode's key",
    )
    arena.add_argument(
        "--arena-size",
        type=arg_type(positive_float),
        metavar="L",
        help="one arena side L for every N instead of --density (the scenario coordinates scale with L / 100)",
    )


def smallest_arena(scenario: str, n_agents: int) -> float:
    """The smallest side whose start area holds ``n_agents`` bodies below the start-packing limit."""
    radius, margin = _default(scenario, "body_radius"), _default(scenario, "start_margin")
    return 2 * margin + math.sqrt(n_agents * math.pi * radius**2 / MAX_START_PACKING)


def check_fits(scenario: str, n_agents: int, arena_size: float, flag: str) -> None:
    """Raise a ``ValueError`` naming ``flag`` unless the scenario's config accepts this swarm and arena.

    Args:
        scenario: A registered scenario name or id.
        n_agents: Swarm size.
        arena_size: Arena side.
        flag: How the user chose the side, for the message (``"--density fixed"``).
    """
    try:
        resolve(scenario).config_cls(n_agents=n_agents, arena_size=arena_size)
    except ValueError as err:
        raise ValueError(
            f"{flag} is invalid for --n {n_agents} in {scenario} (arena side {arena_size:g}): {err}. "
            f"Use --density paper (side {paper_arena_size(n_agents, default_arena_size(scenario)):.1f}) "
            f"or --arena-size {math.ceil(smallest_arena(scenario, n_agents))} or more"
        ) from None
