"""What the leaderboard asks of a scenario: its label, metric, direction and table columns.

Every fact comes from the registered scenario object (:func:`spin_envs.get_scenario`; see
docs/envs.md, "writing your own scenario"), so a scenario registered with
:func:`spin_envs.register` gets its rows, columns and figure panels like the built-in ones.
The leaderboard never compares scenario names; a name that is not registered is an error
that lists the registered ones.

A scenario written in a file of one's own is named as Gymnasium names such envs,
``"module:id"`` (``spin-leaderboard run --scenarios my_scenario:my/Ring-v0``): the module,
which registers the scenario on import, is imported first (the current directory is on
``sys.path`` for the CLI). Local worker processes are forked from the CLI's process and
inherit the registration.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable
from typing import NamedTuple

import spin_envs
from spin_envs.config import did_you_mean
from spin_envs.scenarios.base import Scenario

__all__ = [
    "StressColumn",
    "metric_axis_label",
    "ordered_scenarios",
    "resolve",
    "scenario_label",
    "stress_columns",
]


def resolve(name: str) -> Scenario:
    """The scenario object of a registered short name or id, or of ``"module:id"``.

    Raises:
        ValueError: naming ``name`` and the registered scenarios, or the module that
            could not be imported.
    """
    module, sep, registered = name.partition(":") if isinstance(name, str) else ("", "", name)
    if sep:
        try:
            importlib.import_module(module)
        except (ImportError, ValueError) as err:  # ValueError: an empty module name
            raise ValueError(f"scenario {name!r}: cannot import module {module!r} ({err})") from None
        name = registered
    try:
        return spin_envs.get_scenario(name)
    except (KeyError, ValueError, TypeError):
        raise ValueError(
            f"unknown scenario {name!r}: expected one of {spin_envs.scenario_names()} or a registered id "
            f"{sorted(spin_envs.REGISTRY)} (spin_envs.register adds one)."
            + did_you_mean(name, [*spin_envs.scenario_names(), *spin_envs.REGISTRY])
        ) from None


def scenario_label(name: str) -> str:
    """Display label of a scenario in tables and figures (``"Dispersion"`` for Coverage)."""
    return resolve(name).metric.label


def metric_axis_label(name: str) -> str:
    """The metric's name with its direction, for an axis: ``"spatial entropy ↑"``."""
    metric = resolve(name).metric
    return f"{metric.description} {metric.arrow}"


def ordered_scenarios(names: Iterable[str]) -> list[str]:
    """The distinct ``names`` in registration order (every one must be registered)."""
    registered = spin_envs.scenario_names()
    distinct = list(dict.fromkeys(names))
    position = {name: registered.index(resolve(name).name) for name in distinct}
    return sorted(distinct, key=position.__getitem__)


class StressColumn(NamedTuple):
    """One column of a scenario in the crowded-swarm table (the paper's Table 2).

    Attributes:
        header: Column header (``"Track dist."``, ``"Track P90"``).
        field: Record field it summarises (``"final"``, ``"p90"``, ``"mad"``).
        with_std: Whether the cell shows ``mean ± std`` (else the mean alone).
        paper_key: Column of ``leaderboard/data/paper_table2.csv`` with the paper's value
            (``"track_dist"``: ``track_dist_mean`` and ``track_dist_std``; ``"track_p90"``).
    """

    header: str
    field: str
    with_std: bool
    paper_key: str


def stress_columns(name: str) -> list[StressColumn]:
    """The scenario's Table 2 columns: its final task metric, and P90 and MAD of the
    per-agent distances where the metric is their mean (``MetricInfo.of_distances``)."""
    scenario = resolve(name)
    metric = scenario.metric
    prefix = scenario.column_prefix or scenario.name
    columns = [StressColumn(metric.column or metric.label, "final", True, f"{prefix}_{metric.short or metric.key}")]
    if metric.of_distances:
        head = prefix.capitalize()
        columns += [
            StressColumn(f"{head} P90", "p90", False, f"{prefix}_p90"),
            StressColumn(f"{head} MAD", "mad", False, f"{prefix}_mad"),
        ]
    return columns
