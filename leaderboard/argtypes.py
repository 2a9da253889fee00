"""Argument types shared by the ``spin-leaderboard`` parsers.

A check raises ``ValueError`` naming what is allowed; :func:`arg_type` turns that into
argparse's ``ArgumentTypeError``, so the usage error reads ``argument --flag: <the message>``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any


def arg_type(check: Callable[[str], Any]) -> Callable[[str], Any]:
    """An argparse ``type`` from ``check``: its ``ValueError`` becomes the usage error's message."""

    def parse(text: str) -> Any:
        try:
            return check(text)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    parse.__name__ = getattr(check, "__name__", "value")
    return parse


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = int(text)
    if value < 1:
        raise ValueError(f"expected an integer >= 1, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (text that is no number at all gets the same message)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0 < value < math.inf:
        raise ValueError(f"expected a finite number > 0, got {text!r}")
    return value


_UNITS = {"": 1, "B": 1, "K": 1 << 10, "KIB": 1 << 10, "M": 1 << 20, "MIB": 1 << 20, "G": 1 << 30, "GIB": 1 << 30}


def memory_size(text: str) -> int:
    """A size in bytes of at least 1 MiB: ``4GiB``, ``4G``, ``512MiB``, ``512M`` or a number of bytes."""
    stripped = text.strip().replace(" ", "")
    number = stripped.rstrip("KkMmGgIiBb")
    unit = _UNITS.get(stripped[len(number) :].upper())
    try:
        value = float(number) * unit if unit is not None else math.nan
    except ValueError:
        value = math.nan
    if not (1 << 20) <= value < 1 << 50:
        raise ValueError(f"expected a size of at least 1 MiB such as 4GiB or 512MiB, got {text!r}")
    return int(value)


def nonneg_float(text: str) -> float:
    """A number >= 0."""
    value = float(text)
    if not value >= 0:
        raise ValueError(f"expected a number >= 0, got {text!r}")
    return value
