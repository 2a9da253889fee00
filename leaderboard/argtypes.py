"""Argument types shared by the ``spin-leaderboard`` parsers, and the message for a mistyped flag.

A check raises ``ValueError`` naming what is allowed; :func:`arg_type` turns that into
argparse's ``ArgumentTypeError``, so the usage error reads ``argument --flag: <the message>``.
:func:`unrecognized` words argparse's "unrecognized arguments" as the other usage errors are
worded: what was given, what is allowed and the closest match.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from typing import Any

from spin_envs.config import unknown_name


def arg_type(check: Callable[[str], Any]) -> Callable[[str], Any]:
    """An argparse ``type`` from ``check``: its ``ValueError`` becomes the usage error's message."""

    def parse(text: str) -> Any:
        try:
            return check(text)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    parse.__name__ = getattr(check, "__name__", "value")
    return parse


def unrecognized(parser: argparse.ArgumentParser, extras: Sequence[str]) -> str:
    """The usage error for arguments ``parser`` did not take (``parse_known_args``'s leftovers).

    Args:
        parser: The parser that left them (a subcommand's, so that its own flags are listed).
        extras: The arguments left over, in order.

    Returns:
        For the first unknown option: ``unknown option '--sedes': expected one of --preset,
        …, --no-figures. Did you mean '--seeds'?``; with no option among them, argparse's own
        ``unrecognized arguments: …``.
    """
    # argparse has no public list of a parser's options; its actions are the documented way in.
    options = [s for action in parser._actions for s in action.option_strings if s.startswith("--")]
    for extra in extras:
        if extra.startswith("-") and extra != "-":
            given = extra.partition("=")[0]
            return unknown_name("option", given, options)
    return f"unrecognized arguments: {' '.join(extras)}"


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
