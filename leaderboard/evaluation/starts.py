"""Recorded episode starts: replay the very states that produced a published table.

A start set is an ``.npz`` archive of numbers only (read with ``allow_pickle=False``), one
entry per scenario ``S`` (a registered short name, ``spin_envs.scenario_names()``) and
trial ``k`` = 0 … K − 1:

| key | shape | |
|---|---|---|
| ``S_trialk_positions0`` | ``(N, 2)`` | required: the positions at the start |
| ``S_trialk_targets`` | ``(T + 1, M, 2)`` | required: the targets at every step 0 … T (a moving target's path; static anchors or goals repeated) |
| ``S_trialk_velocities0`` | ``(N, 2)`` | optional (zero) |
| ``S_trialk_seed`` | ``()`` integer | optional: the recorder's own seed, kept in the records |
| ``S_trialk_initial`` | ``()`` | optional: the recorder's task metric at the start |
| ``S_trialk_<policy>_final`` | ``()`` | optional: the recorder's task metric after T steps of ``<policy>`` |

Every start of a set has the same ``N`` and ``T``; an episode of ``steps ≤ T`` replays the
first ``steps + 1`` rows of the path. ``"paper"`` names the packaged
``leaderboard/data/paper_starts_n10.npz``: the 15 starts (N = 10, T = 120, five per scenario)
that produced the paper's Table 1, with the paper's prototype's final metric per trial for
SPIN, APF and CBBA (docs/leaderboard.md, "Table 1 from the paper's starts").

An episode on a recorded start is an :class:`~leaderboard.evaluation.evaluate.EpisodeSpec` with
``start`` set: its ``seed`` is the trial index (it still seeds the policy and any
observation noise), and its record names the set in the key field ``starts``
(:attr:`StartSet.label`: ``"paper"``, or ``"<file name>@<first 12 hex digits of its
SHA-256>"``), so that a rerun never takes a seeded record for a replayed one.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from leaderboard.evaluation.scenarios import ordered_scenarios, resolve, scenario_label
from leaderboard.sandbox.factories import display_name
from spin_envs.validation import check_reset_options

__all__ = ["PAPER", "RecordedStart", "StartSet", "compare_with_recorded", "load_starts"]

#: The name of the packaged start set of the paper's Table 1.
PAPER = "paper"
_PAPER_FILE = "paper_starts_n10.npz"
_KEY = re.compile(
    r"^(?P<scenario>.+)_trial(?P<trial>\d+)_(?P<field>positions0|velocities0|targets|seed|initial|.+_final)$"
)
#: Which option of ``reset`` each array becomes (for errors that name the file's key).
_OPTION_OF = {"positions0": "positions", "velocities0": "velocities", "targets": "target_path"}


@dataclass(frozen=True, eq=False)
class RecordedStart:
    """One recorded episode start (compared and hashed by ``(source, scenario, trial)``).

    Attributes:
        source: The :attr:`StartSet.label` of its set.
        scenario: The scenario's short name.
        trial: Its index ``k`` in the set.
        positions: ``(N, 2)`` positions at the start.
        velocities: ``(N, 2)`` velocities at the start.
        target_path: ``(T + 1, M, 2)`` targets at every step ``0 … T``.
        seed: The recorder's seed, if the file gives it.
        initial: The recorder's task metric at the start, if given.
        finals: ``(policy, final task metric)`` pairs the recorder measured, sorted.
    """

    source: str
    scenario: str
    trial: int
    positions: NDArray[np.float64] = field(repr=False)
    velocities: NDArray[np.float64] = field(repr=False)
    target_path: NDArray[np.float64] = field(repr=False)
    seed: int | None = None
    initial: float | None = None
    finals: tuple[tuple[str, float], ...] = ()

    def _identity(self) -> tuple[str, str, int]:
        return (self.source, self.scenario, self.trial)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RecordedStart) and self._identity() == other._identity()

    def __hash__(self) -> int:
        return hash(self._identity())

    @property
    def n_agents(self) -> int:
        """Swarm size ``N``."""
        return int(self.positions.shape[0])

    @property
    def steps(self) -> int:
        """The recorded horizon ``T`` (the path has ``T + 1`` rows)."""
        return int(self.target_path.shape[0]) - 1

    def final(self, policy: str) -> float | None:
        """The recorder's final metric for ``policy``, or ``None`` if the file gives none."""
        return dict(self.finals).get(policy)

    def reset_options(self, steps: int) -> dict[str, NDArray[np.float64]]:
        """``env.reset`` options that replay this start over ``steps`` steps.

        Raises:
            ValueError: if ``steps`` exceeds the recorded horizon.
        """
        if not 1 <= steps <= self.steps:
            raise ValueError(
                f"steps={steps} is invalid for recorded start {self.source}:{self.scenario}_trial{self.trial}: "
                f"expected 1 … {self.steps} (its target path has {self.steps + 1} rows)"
            )
        return {
            "positions": self.positions.copy(),
            "velocities": self.velocities.copy(),
            "target_path": self.target_path[: steps + 1].copy(),
        }

    def describe(self) -> dict[str, Any]:
        """The ``start`` field of an episode's record: ``trial`` and the recorder's ``seed``."""
        return {"trial": self.trial, "seed": self.seed}


@dataclass(frozen=True)
class StartSet:
    """The recorded starts of one file, by scenario and trial.

    Attributes:
        label: ``"paper"`` or ``"<file name>@<sha256[:12]>"``; the ``starts`` key field of its records.
        starts: Every start, scenarios in registration order, trials ascending.
    """

    label: str
    starts: tuple[RecordedStart, ...]

    @property
    def n_agents(self) -> int:
        """The swarm size ``N`` of every start."""
        return self.starts[0].n_agents

    @property
    def steps(self) -> int:
        """The recorded horizon ``T`` of every start."""
        return self.starts[0].steps

    def scenarios(self) -> list[str]:
        """The scenarios the set covers, in registration order."""
        return list(dict.fromkeys(s.scenario for s in self.starts))

    def trials(self, scenario: str) -> list[int]:
        """The trial indices of ``scenario`` (``0 … K − 1``; empty if it has none)."""
        return [s.trial for s in self.starts if s.scenario == scenario]

    def get(self, scenario: str, trial: int) -> RecordedStart:
        """The start of ``scenario`` trial ``trial``.

        Raises:
            ValueError: naming the scenarios and trials the set holds.
        """
        for s in self.starts:
            if s.scenario == scenario and s.trial == trial:
                return s
        held = ", ".join(f"{name} trials 0…{len(self.trials(name)) - 1}" for name in self.scenarios())
        raise ValueError(f"--starts {self.label} has no {scenario} trial {trial}: it holds {held}")


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:12]


def _read_npz(path: Path, where: str) -> dict[str, NDArray[Any]]:
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError("a single array, not an .npz archive")
        with data:
            return {k: np.asarray(data[k]) for k in data.files}
    except FileNotFoundError:
        raise ValueError(f"{where}: no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise ValueError(f"{where}: cannot read it as an .npz archive of numbers ({err})") from None


def _scalar(arrays: Mapping[str, NDArray[Any]], key: str, where: str, integer: bool = False) -> float | int:
    value = arrays[key]
    kinds = "iu" if integer else "iuf"
    if value.shape != () or value.dtype.kind not in kinds or not math.isfinite(float(value)):
        what = "an integer" if integer else "a finite number"
        raise ValueError(f"{where}: key {key!r} holds a {value.dtype} array of shape {value.shape}: expected {what}")
    return int(value) if integer else float(value)


def _points(arrays: Mapping[str, NDArray[Any]], key: str, ndim: int, where: str, shape: str) -> NDArray[np.float64]:
    value = arrays[key]
    if value.dtype.kind not in "iuf" or value.ndim != ndim or value.shape[-1] != 2 or 0 in value.shape:
        raise ValueError(f"{where}: key {key!r} has shape {value.shape} ({value.dtype}): expected {shape} numbers")
    if not np.isfinite(value).all():
        raise ValueError(f"{where}: key {key!r} holds NaN or inf")
    return value.astype(np.float64)


def _start(
    arrays: Mapping[str, NDArray[Any]], label: str, scenario: str, trial: int, fields: set[str], where: str
) -> RecordedStart:
    prefix = f"{scenario}_trial{trial}_"
    for required in ("positions0", "targets"):
        if required not in fields:
            raise ValueError(
                f"{where}: key {prefix + required!r} is missing (every trial needs positions0 and targets)"
            )
    positions = _points(arrays, prefix + "positions0", 2, where, "(N, 2)")
    path = _points(arrays, prefix + "targets", 3, where, "(T + 1, M, 2)")
    velocities = np.zeros_like(positions)
    if "velocities0" in fields:
        velocities = _points(arrays, prefix + "velocities0", 2, where, "(N, 2)")
    spec = resolve(scenario)
    n, steps = positions.shape[0], path.shape[0] - 1
    if steps < 1:
        raise ValueError(f"{where}: key {prefix + 'targets'!r} has shape {path.shape}: expected T + 1 >= 2 rows")
    cfg = spec.config_cls(n_agents=n, max_cycles=steps)
    options = {"positions": positions, "velocities": velocities, "target_path": path}
    try:
        check_reset_options(options, cfg, spec.n_targets(cfg), steps)
    except ValueError as err:
        message = str(err)
        for name, option in _OPTION_OF.items():
            message = message.replace(f"options[{option!r}]", f"key {prefix + name!r}")
        raise ValueError(f"{where}: {message}") from None
    finals = tuple(
        sorted((f[: -len("_final")], float(_scalar(arrays, prefix + f, where))) for f in fields if f.endswith("_final"))
    )
    return RecordedStart(
        source=label,
        scenario=scenario,
        trial=trial,
        positions=positions,
        velocities=velocities,
        target_path=path,
        seed=int(_scalar(arrays, prefix + "seed", where, integer=True)) if "seed" in fields else None,
        initial=float(_scalar(arrays, prefix + "initial", where)) if "initial" in fields else None,
        finals=finals,
    )


def load_starts(source: str | os.PathLike[str]) -> StartSet:
    """Read and validate a start set: ``"paper"`` (the packaged one) or a path to an ``.npz`` file.

    Raises:
        ValueError: naming the file and the key at fault: an unreadable file, a key outside
            the layout of the module docstring, an unknown scenario, trials that are not
            ``0 … K − 1``, a missing array, a wrong shape, NaN/inf, points outside the
            arena, overlapping bodies, or starts of different ``N`` or ``T``.
    """
    if str(source) == PAPER:
        with resources.as_file(resources.files("leaderboard") / "data" / _PAPER_FILE) as packaged:
            return _load(Path(packaged), PAPER, f"the packaged start set {PAPER!r}")
    path = Path(source)
    where = f"file {str(source)!r}"
    if path.is_dir():
        raise ValueError(f"{where}: is a folder: expected {PAPER!r} or an .npz file")
    label = f"{path.name}@{_digest(path)}" if path.is_file() else str(source)
    return _load(path, label, where)


def _load(path: Path, label: str, where: str) -> StartSet:
    arrays = _read_npz(path, where)
    layout = "'<scenario>_trial<k>_positions0' (N, 2) and '<scenario>_trial<k>_targets' (T + 1, M, 2)"
    if not arrays:
        raise ValueError(f"{where}: holds no arrays: expected {layout}")
    fields: dict[tuple[str, int], set[str]] = {}
    for key in arrays:
        match = _KEY.match(key)
        if match is None:
            raise ValueError(
                f"{where}: key {key!r} is not of the form {layout} (or _velocities0, _seed, _initial, _<policy>_final)"
            )
        name = match["scenario"]
        try:
            scenario = resolve(name).name
        except ValueError as err:
            raise ValueError(f"{where}: key {key!r}: {err}") from None
        if scenario != name:
            raise ValueError(f"{where}: key {key!r} names scenario {name!r}: expected its short name {scenario!r}")
        fields.setdefault((name, int(match["trial"])), set()).add(match["field"])
    starts: list[RecordedStart] = []
    for scenario in ordered_scenarios(name for name, _ in fields):
        trials = sorted(k for name, k in fields if name == scenario)
        if trials != list(range(len(trials))):
            raise ValueError(f"{where}: {scenario} has trials {trials}: expected 0 … K − 1 with none missing")
        starts += [_start(arrays, label, scenario, k, fields[(scenario, k)], where) for k in trials]
    first = starts[0]
    for s in starts[1:]:
        if (s.n_agents, s.steps) != (first.n_agents, first.steps):
            raise ValueError(
                f"{where}: {s.scenario}_trial{s.trial} has N = {s.n_agents}, T = {s.steps}, but "
                f"{first.scenario}_trial{first.trial} has N = {first.n_agents}, T = {first.steps}: a set has one N and T"
            )
    return StartSet(label, tuple(starts))


def _comparable(record: Mapping[str, Any], starts: StartSet) -> bool:
    """Whether a record ran a start of ``starts`` the way the recorder did (no stress, full horizon)."""
    return (
        record.get("starts") == starts.label
        and record.get("steps") == starts.steps
        and not record.get("noise_sigma")
        and not record.get("dropout_rate")
        and record.get("coupling") in (None, "product")
        and record.get("variant") is None
    )


def compare_with_recorded(records: Iterable[Mapping[str, Any]], starts: StartSet) -> list[dict[str, Any]]:
    """Per-trial initial and final task metric of this run beside the recorder's.

    Only records of ``starts`` at its full horizon without stress, for policies whose final
    metric the set records, take part. Each (scenario, policy) gets its trials and a ``mean``
    row.

    Returns:
        Rows with ``Scenario`` and ``Method`` (as in Table 1), ``Trial`` (or ``"mean"``),
        ``Seed`` (the recorder's), ``Init. recorded``, ``Init.``, ``Final recorded``,
        ``Final``, ``Δ final`` (this run's minus the recorder's) and, in the mean rows,
        ``max |Δ|``; scenarios in the set's order, policies in the records' order.
    """
    by_cell: dict[tuple[str, str], dict[int, Mapping[str, Any]]] = {}
    for r in records:
        if _comparable(r, starts):
            by_cell.setdefault((r["scenario"], r["policy"]), {})[int(r["seed"])] = r
    rows: list[dict[str, Any]] = []
    recorded_for = {p for s in starts.starts for p, _ in s.finals}
    policies = [p for p in dict.fromkeys(policy for _, policy in by_cell) if p in recorded_for]
    for scenario in starts.scenarios():
        for policy in policies:
            got = by_cell.get((scenario, policy), {})
            cell: list[dict[str, Any]] = []
            for trial in starts.trials(scenario):
                start, record = starts.get(scenario, trial), got.get(trial)
                recorded = start.final(policy)
                if record is None or recorded is None:
                    continue
                final = float(record["final"])
                cell.append(
                    {
                        "Scenario": scenario_label(scenario),
                        "Method": display_name(policy),
                        "Trial": trial,
                        "Seed": start.seed,
                        "Init. recorded": start.initial,
                        "Init.": float(record["initial"]),
                        "Final recorded": recorded,
                        "Final": final,
                        "Δ final": final - recorded,
                    }
                )
            if cell:
                rows += cell + [_mean_row(cell)]
    return rows


def _mean_row(cell: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    def mean(name: str) -> float | None:
        values = [r[name] for r in cell if r[name] is not None]
        return float(np.mean(values)) if len(values) == len(cell) else None

    row = {"Scenario": cell[0]["Scenario"], "Method": cell[0]["Method"], "Trial": "mean", "Seed": None}
    row |= {name: mean(name) for name in ("Init. recorded", "Init.", "Final recorded", "Final", "Δ final")}
    return row | {"max |Δ|": max(abs(r["Δ final"]) for r in cell)}
