"""Turning a policy name into a policy, checking what it returns, and fingerprinting what it is.

A third-party policy is any importable callable ``factory(env) -> policy`` whose result
obeys the protocol of :class:`spin_policies.Policy` (``reset(seed)``, ``act(obs_dict)``,
optionally ``behaviour_distribution()``). It is named on the command line as
``package.module:factory`` (an attribute path such as ``module:Class.from_env`` works too).
Naming it runs that module's code, with your permissions. Every factory, built-in or not,
receives the observation-only :class:`~leaderboard.sandbox.view.PolicyEnvView` of the env, never
the env itself.

A fingerprint says what produced a record, so that a rerun reuses a record only while it
still holds: ``spin-bench <version>`` for a built-in policy (plus the SHA-256 of the
checkpoint file's bytes for MAPPO), ``source sha256:…`` over the module's source and that of
the local modules it imports for a third-party one (:func:`module_fingerprint`), at import or
later, in its factory or its ``act`` (its host adds those as they appear), and the data files
it declares in a module attribute :data:`DATA_FILES_ATTRIBUTE`, e.g.
``SPIN_BENCH_DATA_FILES = ("weights.npz",)`` (paths relative to the module's folder).
Environment variables a policy reads are not covered.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import json
import os
import stat
import sys
import sysconfig
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import spin_policies
from leaderboard.methods import method_entry
from leaderboard.sandbox.view import EnvDescription, PolicyEnvView

__all__ = [
    "DATA_FILES_ATTRIBUTE",
    "MAX_CHECKPOINT_BYTES",
    "MAX_FILE_BYTES",
    "PolicyError",
    "build_policy",
    "check_actions",
    "display_name",
    "file_digest",
    "is_third_party",
    "load_factory",
    "local_modules",
    "module_fingerprint",
    "policy_fingerprint",
    "read_regular_file",
    "validate_policy_name",
]

#: Tolerance on the action box: float32 rounding of a value in [0, 1] stays inside it.
ACTION_TOL = 1e-6
#: spin-bench's own packages: their code is covered by the package version, not by a source hash.
OWN_PACKAGES = ("spin_envs", "spin_policies", "mappo_training", "leaderboard")
#: The largest policy source or declared data file that is hashed for a fingerprint.
MAX_FILE_BYTES = 64 << 20
#: The module attribute in which a policy declares the data files its fingerprint covers.
DATA_FILES_ATTRIBUTE = "SPIN_BENCH_DATA_FILES"
#: The largest checkpoint accepted (the shipped ones are a small fraction of it).
MAX_CHECKPOINT_BYTES = 256 << 20


class PolicyError(ValueError):
    """A policy could not be built, or broke the protocol (for example, actions outside the space)."""


def is_third_party(name: str) -> bool:
    """Whether ``name`` is a ``module:factory`` reference rather than a built-in name."""
    return ":" in name


def display_name(name: str, coupling: str | None = None, variant: str | None = None) -> str:
    """The table label of a policy: ``SPIN``, ``SPIN (interference)``, ``mypkg:make``…"""
    label = method_entry(name).label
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
    """Import the factory named ``module:attr[.attr…]`` (this runs the module's code).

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


def check_protocol(policy: Any, who: str) -> Any:
    """``policy`` if it has callable ``reset`` and ``act``."""
    missing = [m for m in ("reset", "act") if not callable(getattr(policy, m, None))]
    if missing:
        raise PolicyError(f"policy {who!r} built a {type(policy).__name__} without {missing}: see spin_policies.Policy")
    return policy


def _view(env: Any) -> PolicyEnvView:
    return env if isinstance(env, PolicyEnvView) else PolicyEnvView(EnvDescription.of(env))


def build_policy(policy: str | Callable[[Any], Any], env: Any, options: Mapping[str, Any] | None = None) -> Any:
    """Build a policy for ``env`` in this process, from the env's observation-only view.

    Args:
        policy: A built-in name, ``"module:factory"`` or a factory callable.
        env: The env the policy will act in (or its :class:`PolicyEnvView`); the factory gets the view.
        options: Config overrides (built-in policies only).

    Raises:
        PolicyError: if it cannot be imported or built, or does not obey the protocol.
    """
    options = dict(options or {})
    view = _view(env)
    if isinstance(policy, str) and not is_third_party(policy):
        validate_policy_name(policy)
        try:
            return spin_policies.make(policy, view, **options)
        except Exception as err:
            raise PolicyError(f"cannot build policy {policy!r}: {type(err).__name__}: {err}") from err
    if options:
        raise PolicyError(f"options {sorted(options)} apply to built-in policies only, not to {policy!r}")
    who = policy if isinstance(policy, str) else str(getattr(policy, "__qualname__", repr(policy)))
    factory = load_factory(policy) if isinstance(policy, str) else policy
    try:
        built = factory(view)
    except Exception as err:
        raise PolicyError(f"policy factory {who!r} failed: {type(err).__name__}: {err}") from err
    return check_protocol(built, who)


def check_actions(actions: Any, agents: Sequence[str], who: str) -> NDArray[np.float64]:
    """Validate a joint action dict against ``Box(0, 1, (5,))`` per agent; return ``(N, 5)`` float64.

    Raises:
        PolicyError: naming the agent whose action is not 5 finite real numbers in ``[0, 1]``.
    """
    if not isinstance(actions, Mapping):
        raise PolicyError(f"policy {who!r} returned {type(actions).__name__}: expected a dict keyed by agent")
    if set(actions) != set(agents):
        missing = [a for a in agents if a not in actions][:5]
        unknown = sorted(map(str, set(actions) - set(agents)))[:5]
        raise PolicyError(f"policy {who!r} returned actions for the wrong agents: missing {missing}, unknown {unknown}")
    try:  # the common case in one conversion; anything unusual goes through the per-agent checks below
        fast = np.array([actions[a] for a in agents])
    except (TypeError, ValueError):
        fast = None
    if fast is not None and fast.dtype.kind in "fiu" and fast.shape == (len(agents), 5):
        fast = fast.astype(np.float64)
        if np.isfinite(fast).all() and fast.min() >= -ACTION_TOL and fast.max() <= 1 + ACTION_TOL:
            return fast
    rows = []
    for agent in agents:
        try:
            raw = np.asarray(actions[agent])
            if np.iscomplexobj(raw):
                raise TypeError("complex numbers are not actions")
            row = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError) as err:  # ragged, complex, strings, objects
            raise PolicyError(f"policy {who!r}: action of {agent} is not 5 real numbers ({err})") from None
        if row.shape != (5,):
            raise PolicyError(f"policy {who!r}: action of {agent} has shape {row.shape}, expected (5,)")
        if not np.all(np.isfinite(row)) or row.min() < -ACTION_TOL or row.max() > 1 + ACTION_TOL:
            raise PolicyError(
                f"policy {who!r}: action of {agent} is {np.round(row, 4).tolist()}, outside the action space "
                "Box(0, 1, (5,)) [hold, left, right, down, up]"
            )
        rows.append(row)
    return np.stack(rows)


# ----------------------------------------------------------------------------- fingerprints


@functools.lru_cache(maxsize=1)
def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("spin-bench")
    except PackageNotFoundError:
        import spin_envs

        return spin_envs.__version__


_KINDS = {stat.S_IFIFO: "a FIFO", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device"}
_KINDS |= {stat.S_IFSOCK: "a socket", stat.S_IFDIR: "a folder"}


def read_regular_file(path: str | Path, max_bytes: int = MAX_FILE_BYTES, what: str = "file") -> bytes:
    """The bytes of ``path`` if it is a regular file (a symlink to one counts) of at most ``max_bytes``.

    It never blocks or reads without bound: the file is opened non-blocking (a FIFO swapped in
    after a check does not wait for a writer) and its type and size are read from the open
    descriptor, so a FIFO, a device (``/dev/zero``), a socket or an oversized file is refused
    before any byte is read, and at most ``max_bytes + 1`` bytes are ever read.

    Raises:
        OSError: if it cannot be opened.
        ValueError: naming the file, if it is not a regular file or is larger than ``max_bytes``.
    """
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = _KINDS.get(stat.S_IFMT(info.st_mode), "not a regular file")
            raise ValueError(f"{what} {path} is invalid: it is {kind}; expected a regular file")
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > max_bytes or info.st_size > max_bytes:
            raise ValueError(
                f"{what} {path} is invalid: it has more than {max_bytes:,} bytes; expected at most {max_bytes:,}"
            )
        return b"".join(chunks)
    finally:
        os.close(fd)


@functools.lru_cache(maxsize=64)
def _file_digest(path: str, size: int, mtime_ns: int, max_bytes: int, what: str) -> str:
    # Keyed by size and mtime as well, so that a file rewritten during a sweep is read again.
    return hashlib.sha256(read_regular_file(path, max_bytes, what)).hexdigest()


def file_digest(path: str | Path, max_bytes: int = MAX_FILE_BYTES, what: str = "file") -> str | None:
    """SHA-256 of a regular file's bytes (see :func:`read_regular_file`), or ``None`` if it cannot be read.

    Raises:
        ValueError: naming the file, if it is not a regular file or is larger than ``max_bytes``.
    """
    try:
        info = os.stat(path)
        return _file_digest(str(path), info.st_size, info.st_mtime_ns, max_bytes, what)
    except OSError:
        return None


def policy_fingerprint(name: str, scenario: str, options: Mapping[str, Any] | None = None) -> str:
    """The fingerprint of a built-in policy: the package version, and a learned policy's checkpoint bytes.

    Raises:
        PolicyError: naming the file, if the checkpoint is not a regular file of at most
            :data:`MAX_CHECKPOINT_BYTES` (a FIFO, ``/dev/zero``, an oversized file).
    """
    text = f"spin-bench {_package_version()}"
    entry = method_entry(name)
    if entry.needs_checkpoint:
        path = entry.checkpoint_path(scenario, dict(options or {}))
        try:
            digest = file_digest(path, MAX_CHECKPOINT_BYTES, f"{name} checkpoint") if path else None
        except ValueError as err:
            raise PolicyError(str(err)) from None
        text += f"; checkpoint sha256:{digest[:16]}" if digest else "; checkpoint missing"
    return text


def _is_local_source(path: str) -> bool:
    """Whether ``path`` is user code: outside the standard library, site-packages and spin-bench."""
    resolved = Path(path).resolve()
    roots = {sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib", "purelib", "platlib")}
    own = {str(Path(__file__).resolve().parents[2] / p) for p in OWN_PACKAGES}
    return not any(resolved.is_relative_to(Path(r).resolve()) for r in roots | own)


def local_modules(names: Iterable[str]) -> set[str]:
    """Those of ``names`` whose module in ``sys.modules`` has local source (user code, see the module doc)."""
    found = set()
    for name in names:
        path = getattr(sys.modules.get(name), "__file__", None)
        if isinstance(path, str) and _is_local_source(path):
            found.add(name)
    return found


def declared_data_files(module_name: str) -> list[str]:
    """The data files the module declares in :data:`DATA_FILES_ATTRIBUTE`, as absolute paths.

    Raises:
        PolicyError: if the attribute is not a sequence of path strings.
    """
    module = sys.modules.get(module_name)
    declared = getattr(module, DATA_FILES_ATTRIBUTE, ())
    if isinstance(declared, (str, bytes)) or not all(isinstance(p, str) for p in declared):
        raise PolicyError(
            f"{module_name}.{DATA_FILES_ATTRIBUTE}={declared!r} is invalid: expected a tuple of path strings"
        )
    folder = Path(str(getattr(module, "__file__", None) or ".")).parent
    return [str(folder / p) for p in declared]


def module_fingerprint(module_name: str, imported: Iterable[str] = ()) -> str:
    """``source sha256:…`` over a third-party module's file, the local modules it imported and its data files.

    Args:
        module_name: The policy's module (already imported).
        imported: Names of the modules it added to ``sys.modules`` (at import or since); those
            whose source is local (not the standard library, an installed package or spin-bench)
            count too.

    Raises:
        PolicyError: if a source or declared data file is not a regular file of at most
            :data:`MAX_FILE_BYTES`, or the declaration is malformed.
    """
    files: dict[str, str | None] = {}
    data = declared_data_files(module_name)
    try:
        for name in sorted({module_name, *imported}):
            path = getattr(sys.modules.get(name), "__file__", None)
            if path and (name == module_name or _is_local_source(path)):
                files[name] = file_digest(path, MAX_FILE_BYTES, "policy source")
        for path in data:
            files[f"data:{path}"] = file_digest(path, MAX_FILE_BYTES, f"{DATA_FILES_ATTRIBUTE} entry")
    except ValueError as err:
        raise PolicyError(f"policy module {module_name!r}: {err}") from None
    blob = json.dumps(files, sort_keys=True).encode()
    return f"source sha256:{hashlib.sha256(blob).hexdigest()[:16]}"
