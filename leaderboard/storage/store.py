"""The results file: one JSON record per episode, resumable, validated on read.

One episode is one JSON object on one line of ``results.jsonl``. A sweep appends a line as
each episode finishes, and a rerun reuses the records already there whose key and policy
fingerprint match (and whose metrics are valid), so an interrupted sweep resumes where it
stopped; :func:`differing_fields` tells two records of one episode apart. The summaries and
table files derived from the records are :mod:`leaderboard.reports.table_files`.

Non-finite floats are written as JSON's common extension (``NaN``, ``Infinity``), which
Python's ``json`` reads back; ``min_pairwise_distance`` is ``inf`` for a single agent.
"""

from __future__ import annotations

import json
import numbers
import os
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal, NamedTuple, overload

import numpy as np

from leaderboard.methods import METHODS

__all__ = [
    "DEFAULT_GROUP_BY", "KEY_FIELDS", "CorruptRecordError", "EpisodeKey", "LoadResult",
    "VOLATILE_FIELDS", "ResultStore", "current_records", "differing_fields", "episode_key", "table_order",
]  # fmt: skip

KEY_FIELDS: tuple[str, ...] = (
    "scenario", "policy", "n_agents", "seed", "steps",
    "noise_sigma", "dropout_rate", "coupling", "variant", "starts", "arena_size",
)  # fmt: skip
"""Fields that identify an episode; the last six may be absent from a record (``starts``:
the recorded start set of :mod:`leaderboard.evaluation.starts`, absent or null for seeded starts;
``arena_size``: the arena side ``L`` the episode ran in, so that runs at two densities never
share records)."""

KEY_DEFAULTS: dict[str, Any] = {
    "noise_sigma": 0.0, "dropout_rate": 0.0, "coupling": None, "variant": None, "starts": None, "arena_size": None,
}  # fmt: skip

DEFAULT_GROUP_BY: tuple[str, ...] = tuple(f for f in KEY_FIELDS if f != "seed")
"""A summary row per configuration, aggregated over seeds."""

EpisodeKey = tuple[str, str, int, int, int, float, float, str | None, str | None, str | None, float | None]


class CorruptRecordError(ValueError):
    """A line of the results file is not a complete JSON object.

    Attributes:
        path: the results file.
        line_number: 1-based number of the first bad line.
        reason: what is wrong with it.
    """

    def __init__(self, path: Path, line_number: int, reason: str) -> None:
        super().__init__(f"{path}:{line_number}: corrupt record ({reason})")
        self.path = path
        self.line_number = line_number
        self.reason = reason


class LoadResult(NamedTuple):
    """What a lenient :meth:`ResultStore.load` returns.

    Attributes:
        records: the good records, in file order.
        bad_lines: 1-based numbers of the lines that could not be read as records.
    """

    records: list[dict[str, Any]]
    bad_lines: list[int]


# ----------------------------------------------------------------------------- keys


def _key_int(record: Mapping[str, Any], field: str) -> int:
    value = record[field]
    integral = isinstance(value, numbers.Real) and float(value).is_integer()
    if isinstance(value, bool) or not integral:
        raise ValueError(f"record field {field!r} must be an integer, got {value!r}")
    return int(value)


def _key_str(record: Mapping[str, Any], field: str) -> str:
    value = record[field]
    if not isinstance(value, str) or not value:
        raise ValueError(f"record field {field!r} must be a non-empty string, got {value!r}")
    return value


def _key_optional_str(record: Mapping[str, Any], field: str) -> str | None:
    value = record.get(field)
    if value is None or value == "":
        return None
    if not isinstance(value, str):
        raise ValueError(f"record field {field!r} must be a string or null, got {value!r}")
    return value


def _key_float(record: Mapping[str, Any], field: str) -> float:
    value = record.get(field, KEY_DEFAULTS[field])
    if value is None:
        value = KEY_DEFAULTS[field]
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"record field {field!r} must be a number, got {value!r}")
    return float(value)


def _key_optional_float(record: Mapping[str, Any], field: str) -> float | None:
    value = record.get(field)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"record field {field!r} must be a number or null, got {value!r}")
    return float(value)


def episode_key(record: Mapping[str, Any]) -> EpisodeKey:
    """The identity of an episode, normalised so that ``0`` and ``0.0`` give the same key.

    Args:
        record: a result record with ``scenario``, ``policy``, ``n_agents``, ``seed`` and
            ``steps``, and optionally ``noise_sigma`` (default 0.0), ``dropout_rate``
            (default 0.0), ``coupling``, ``variant`` and ``starts`` (default ``None``; ``""``
            counts as absent) and ``arena_size`` (default ``None``).

    Returns:
        ``(scenario, policy, n_agents, seed, steps, noise_sigma, dropout_rate, coupling,
        variant, starts, arena_size)``.
    """
    missing = [f for f in KEY_FIELDS[:5] if f not in record]
    if missing:
        raise ValueError(f"record lacks the episode key fields {missing}; required: {KEY_FIELDS[:5]}")
    return (
        _key_str(record, "scenario"),
        _key_str(record, "policy"),
        _key_int(record, "n_agents"),
        _key_int(record, "seed"),
        _key_int(record, "steps"),
        _key_float(record, "noise_sigma"),
        _key_float(record, "dropout_rate"),
        _key_optional_str(record, "coupling"),
        _key_optional_str(record, "variant"),
        _key_optional_str(record, "starts"),
        _key_optional_float(record, "arena_size"),
    )


# ----------------------------------------------------------------------------- the file


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"record values must be JSON-serialisable, got {type(value).__name__}")


def _encode_line(record: Mapping[str, Any]) -> bytes:
    if not isinstance(record, Mapping):
        raise TypeError(f"record must be a mapping, got {type(record).__name__}")
    bad_keys = [k for k in record if not isinstance(k, str)]
    if bad_keys:
        raise TypeError(f"record keys must be strings, got {bad_keys!r}")
    # json.dumps escapes newlines inside strings, so the record is exactly one line.
    text = json.dumps(dict(record), default=_json_default, ensure_ascii=False)
    return (text + "\n").encode("utf-8")


class ResultStore:
    """An append-only ``results.jsonl``: one JSON object per line, one line per episode.

    Args:
        path: the results file; it and its parent directories are created on first append.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"ResultStore({str(self.path)!r})"

    def append(self, record: Mapping[str, Any]) -> None:
        """Appends ``record`` as one line and fsyncs it before returning.

        Args:
            record: a JSON-serialisable mapping with string keys (numpy scalars and arrays
                are converted).
        """
        line = _encode_line(record)
        # Why O_APPEND and one os.write rather than rewriting the file through a temporary
        # copy: an append costs O(1) instead of O(file) per episode (a rewrite makes a sweep
        # quadratic), and concurrent workers appending to the same file cannot lose each
        # other's records, where read-copy-replace would need a lock. The kernel places each
        # O_APPEND write at the end of the file as a whole, so lines do not interleave. A
        # crash mid-write can leave only a final line without its newline; load() reports it
        # as corrupt (it never parses as a record) and the next append starts on a fresh line
        # so that the damage stays confined to that one line.
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # A concurrent append caught mid-write can at worst make this add a blank line, which
        # load() ignores.
        if self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, "rb") as existing:
                existing.seek(-1, os.SEEK_END)
                if existing.read(1) != b"\n":
                    line = b"\n" + line
        flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_BINARY", 0)
        fd = os.open(self.path, flags, 0o666)
        try:
            written = os.write(fd, line)
            if written != len(line):
                raise OSError(f"short write to {self.path}: {written} of {len(line)} bytes")
            os.fsync(fd)
        finally:
            os.close(fd)

    @overload
    def load(self, strict: Literal[True] = ...) -> list[dict[str, Any]]: ...

    @overload
    def load(self, strict: Literal[False]) -> LoadResult: ...

    def load(self, strict: bool = True) -> list[dict[str, Any]] | LoadResult:
        """Reads every record; a missing file holds none.

        A line is corrupt if it is not valid UTF-8 JSON, is not a JSON object, or is a last
        line without its newline (a write that was cut off). Blank lines are ignored.

        Args:
            strict: raise on the first corrupt line (``True``), or return the good records
                with the numbers of the bad lines and emit a warning (``False``).

        Returns:
            The records (strict), or a :class:`LoadResult` (lenient).

        Raises:
            CorruptRecordError: in strict mode, naming the first bad line.
        """
        numbered, bad = self._read(strict)
        records = [record for _, record in numbered]
        if strict:
            return records
        if bad:
            warnings.warn(f"{self.path}: skipped corrupt lines {bad}", stacklevel=2)
        return LoadResult(records, bad)

    def load_numbered(self) -> tuple[list[tuple[int, dict[str, Any]]], list[int]]:
        """A lenient :meth:`load` without the warning: ``([(line number, record), ...], bad line numbers)``."""
        return self._read(strict=False)

    def _read(self, strict: bool) -> tuple[list[tuple[int, dict[str, Any]]], list[int]]:
        numbered: list[tuple[int, dict[str, Any]]] = []
        bad: list[int] = []
        data = self.path.read_bytes() if self.path.exists() else b""
        lines = data.split(b"\n")
        for number, raw in enumerate(lines, start=1):
            is_last = number == len(lines)
            if not raw.strip():
                continue
            reason = None
            if is_last:
                reason = "last line has no newline: an interrupted write"
            else:
                try:
                    value = json.loads(raw.decode("utf-8"))
                except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                    reason = f"not valid JSON: {exc}"
                else:
                    if isinstance(value, dict):
                        numbered.append((number, value))
                    else:
                        reason = f"a JSON {type(value).__name__}, not an object"
            if reason is not None:
                if strict:
                    raise CorruptRecordError(self.path, number, reason)
                bad.append(number)
        return numbered, bad

    def done_keys(self) -> set[EpisodeKey]:
        """Keys of the episodes already recorded, for a rerun to skip.

        Corrupt lines are skipped with a warning (their episodes count as not done, so they
        are rerun); a good record without the key fields raises ``ValueError``.
        """
        records, _ = self.load(strict=False)
        return {episode_key(r) for r in records}


#: Fields that legitimately differ between two runs of the same episode.
VOLATILE_FIELDS: frozenset[str] = frozenset({"timing", "git_revision", "version"})


def differing_fields(a: Mapping[str, Any], b: Mapping[str, Any], ignore: Iterable[str] = VOLATILE_FIELDS) -> list[str]:
    """Fields (other than ``ignore``) whose values differ between two records of one episode."""
    skip = set(ignore)
    return sorted(k for k in set(a) | set(b) if k not in skip and a.get(k) != b.get(k))


def table_order(record: Mapping[str, Any]) -> tuple[Any, ...]:
    """The sort key of a record in the tables: the built-in methods in the registry's order, then
    third-party policies by name; within a method by variant, coupling, N, noise, dropout, seed.

    Episodes finish in any order on several workers, so a results file's lines are in no
    particular order; this key makes the rows (and their order) the same from any file.
    """
    policy = str(record.get("policy"))
    rank = list(METHODS).index(policy) if policy in METHODS else len(METHODS)
    return (
        rank,
        policy if rank == len(METHODS) else "",
        str(record.get("variant") or ""),
        str(record.get("coupling") or ""),
        int(record.get("n_agents") or 0),
        float(record.get("noise_sigma") or 0.0),
        float(record.get("dropout_rate") or 0.0),
        int(record.get("seed") or 0),
    )


def current_records(records: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The records a table shows, in :func:`table_order`.

    One record per episode key, the last written (a rerun appends, it never rewrites); and
    of each (policy, scenario, variant) only the records with the fingerprint of its latest
    one, so that the rows of an edited policy never average its old and new code. ``table.md``
    and ``spin-leaderboard site`` both select through this function.
    """
    latest: dict[EpisodeKey, dict[str, Any]] = {}
    for record in records:
        key = episode_key(record)
        latest.pop(key, None)  # re-inserted last: dict order is the order of the newest lines
        latest[key] = dict(record)
    fingerprint: dict[tuple[Any, ...], Any] = {}
    for record in latest.values():
        fingerprint[(record.get("policy"), record.get("scenario"), record.get("variant"))] = record.get("fingerprint")
    chosen = [
        r
        for r in latest.values()
        if r.get("fingerprint") == fingerprint[(r.get("policy"), r.get("scenario"), r.get("variant"))]
    ]
    return sorted(chosen, key=table_order)
