"""Third-party policies run in a process of their own, which never holds the env.

:class:`PolicyHost` starts the process, which imports the policy's module (computing its
:func:`~leaderboard.sandbox.factories.module_fingerprint`) and then serves requests: ``build``
(``factory(view)`` on a :class:`~leaderboard.sandbox.view.PolicyEnvView`), ``reset(seed)`` and
``act(observations)``. The evaluator keeps the live env: it sends each step's observations
and gets back the actions as an ``(N, 5)`` float64 array (and the behaviour distribution, if
any), already checked against the action space. Replies travel as a JSON header and raw
float64 bytes (:func:`pack` / :func:`unpack`), never as pickles, so nothing the policy's
process sends is executed by the evaluator.

Every request has a deadline (:class:`Deadline`, from ``--episode-timeout``): a host that
does not answer in time is killed, and so is one that sends garbage; one that exits
(``os._exit``, a crash) is reported with its exit code. ``SystemExit`` and
``KeyboardInterrupt`` raised by the policy are caught in its process and reported like any
other exception. A host ends with its parent (:func:`die_with_parent`).
"""

from __future__ import annotations

import atexit
import ctypes
import gc
import glob
import json
import math
import multiprocessing
import multiprocessing.util  # noqa: F401  (its exit hook must be registered before ours)
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from numpy.typing import NDArray

from leaderboard.sandbox.confine import PolicyLimits, confine, cpu_seconds_used, kill_tree
from leaderboard.sandbox.factories import (
    PolicyError,
    check_actions,
    check_protocol,
    load_factory,
    local_modules,
    module_fingerprint,
)
from leaderboard.sandbox.view import EnvDescription, PolicyEnvView
from leaderboard.sandbox.wire import MAX_REPLY_BYTES, pack, unpack

__all__ = [
    "Deadline",
    "PolicyHost",
    "PolicyTimeout",
    "RemotePolicy",
    "close_hosts",
    "die_with_parent",
    "host_for",
    "pack",
    "remove_scratch",
    "unpack",
]

#: Scratch folders are ``$TMPDIR/spin-policy-<pid of the process that started the host>-XXXX``.
SCRATCH_PREFIX = "spin-policy-"
_PR_SET_PDEATHSIG = 1


class PolicyTimeout(PolicyError):
    """A policy (or the import of its module) did not finish within the episode timeout."""


@dataclass(frozen=True)
class Deadline:
    """A point in ``time.monotonic()`` time, and the timeout it came from (for messages)."""

    at: float
    seconds: float

    @classmethod
    def after(cls, seconds: float | None) -> Deadline:
        """``seconds`` from now; ``None`` never expires."""
        if seconds is None:
            return cls(math.inf, math.inf)
        return cls(time.monotonic() + float(seconds), float(seconds))

    def remaining(self) -> float:
        return self.at - time.monotonic()


# ----------------------------------------------------------------------------- processes


def die_with_parent(parent_pid: int) -> None:
    """End this process as soon as ``parent_pid`` (its parent) ends, even by ``kill -9``.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``. Elsewhere: a daemon thread that polls
    ``os.getppid()``. Either way a parent that is already gone ends this process at once.
    """
    armed = False
    if sys.platform.startswith("linux"):
        try:
            armed = ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent_pid:
        os._exit(1)
    if not armed:

        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def mp_context() -> Any:  # a ForkContext or a SpawnContext
    """The context new processes are started with, after flushing this process's output."""
    # A forked child inherits unflushed output buffers and would write them a second time.
    sys.stdout.flush()
    sys.stderr.flush()
    # fork starts a process in milliseconds with the parent's imports and sys.path; where it
    # is unavailable (or unsafe, on macOS) spawn is used and sys.path is passed on.
    return multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")


def _describe(err: BaseException) -> str:
    text = str(err)
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _host_main(
    conn: Connection,
    name: str,
    parent_pid: int,
    path: list[str],
    limits: PolicyLimits,
    scratch: str,
    given: Callable[[Any], Any] | None = None,
) -> None:
    """The policy's process: confine, import, then answer build / reset / act until told to stop."""
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the evaluator's to handle
    sys.path[:] = path
    os.dup2(2, 1)  # the policy's prints go to stderr, away from the tables on stdout

    def send(data: bytes) -> None:
        try:
            conn.send_bytes(data)
        except (OSError, ValueError):  # the evaluator is gone
            os._exit(0)

    try:
        status = confine(limits, scratch, {conn.fileno()})
    except (OSError, ValueError) as err:
        send(pack({"error": f"cannot start the sandbox of policy {name!r}: {_describe(err)}"}))
        os._exit(0)
    # The streams may have wrapped a descriptor that confine() closed (a caller's capture file).
    sys.stdout, sys.stderr = (open(fd, "w", buffering=1, errors="backslashreplace", closefd=False) for fd in (1, 2))
    before = set(sys.modules)
    module = name.partition(":")[0] if given is None else str(getattr(given, "__module__", "__main__"))
    try:
        factory = load_factory(name) if given is None else given
        imported = set(sys.modules) - before
        fingerprint = module_fingerprint(module, imported)
    except PolicyError as err:
        memory = isinstance(err.__cause__, MemoryError)
        send(pack({"error": f"policy {name!r} {limits.memory_message()} at import" if memory else str(err)}))
        os._exit(0)
    except MemoryError:
        send(pack({"error": f"policy {name!r} {limits.memory_message()} at import"}))
        os._exit(0)
    except BaseException as err:  # SystemExit, KeyboardInterrupt at import
        send(pack({"error": f"cannot import the module of policy {name!r}: {_describe(err)}"}))
        os._exit(0)
    send(pack({"fingerprint": fingerprint, "landlock_abi": status.abi, "missing": list(status.missing)}))
    policy: Any = None
    agents: tuple[str, ...] = ()
    seen = len(sys.modules)

    def refreshed() -> dict[str, str]:
        """The fingerprint again, if the last request imported a local module (the factory's or act's own)."""
        nonlocal seen, fingerprint
        if len(sys.modules) == seen:  # the common case, in a step's time: nothing imported
            return {}
        seen = len(sys.modules)
        late = local_modules(set(sys.modules) - before - imported)
        if not late:
            return {}
        imported.update(late)
        fingerprint = module_fingerprint(module, imported)
        return {"fingerprint": fingerprint}

    while True:
        try:
            op, payload = conn.recv()
        except (EOFError, OSError):
            os._exit(0)
        try:
            if op == "close":
                os._exit(0)
            if op == "build":
                view = PolicyEnvView(payload)
                try:
                    policy = factory(view)
                except Exception as err:
                    raise PolicyError(f"policy factory {name!r} failed: {_describe(err)}") from None
                policy, agents = check_protocol(policy, name), payload.agents
                send(pack({"ok": True, **refreshed()}))
            elif op == "reset":
                policy.reset(payload)
                send(pack({"ok": True, **refreshed()}))
            elif op == "act":
                observations = dict(zip(agents, payload, strict=True))
                actions = check_actions(policy.act(observations), agents, name)
                getter = getattr(policy, "behaviour_distribution", None)
                dist = getter() if callable(getter) else None
                arrays = {"actions": actions}
                if dist is not None:
                    try:
                        arrays["distribution"] = np.asarray(dist, dtype=np.float64)
                    except (TypeError, ValueError) as err:
                        raise PolicyError(f"policy {name!r}: behaviour_distribution() is not numeric ({err})") from None
                send(pack({"ok": True, **refreshed()}, arrays))
        except PolicyError as err:
            memory = isinstance(err.__cause__, MemoryError) or "MemoryError" in str(err)
            send(pack({"error": f"policy {name!r} {limits.memory_message()} in {op}()" if memory else str(err)}))
        except MemoryError:
            send(pack({"error": f"policy {name!r} {limits.memory_message()} in {op}()"}))
        except BaseException as err:  # anything the policy raises, SystemExit included
            send(pack({"error": f"policy {name!r} raised {_describe(err)} in {op}()"}))


class PolicyHost:
    """The client end of a third-party policy's process (see the module docstring).

    Args:
        name: ``module:factory``, or the records' name of ``factory``.
        limits: The limits of its process (:mod:`leaderboard.sandbox.confine`).
        factory: A factory object to run instead of importing ``name`` (it reaches the process
            by ``fork``, or pickled where processes are spawned).
    """

    def __init__(
        self, name: str, limits: PolicyLimits | None = None, factory: Callable[[Any], Any] | None = None
    ) -> None:
        self.name, self.limits = name, limits or PolicyLimits()
        self.fingerprint: str | None = None
        #: The Landlock ABI the process runs under (0: none) and what that leaves unenforced.
        self.landlock_abi: int | None = None
        self.missing: list[str] = []
        self.scratch = tempfile.mkdtemp(prefix=f"{SCRATCH_PREFIX}{os.getpid()}-")
        self._killed = False
        ctx = mp_context()
        self.conn, child = ctx.Pipe()
        # Not a daemon: a policy may start processes of its own. It ends with its parent anyway.
        self.process = ctx.Process(
            target=_host_main,
            args=(child, name, os.getpid(), list(sys.path), self.limits, self.scratch, factory),
            name=f"policy {name}",
            daemon=False,
        )
        self.process.start()
        child.close()

    @property
    def alive(self) -> bool:
        return self.process.is_alive() and not self.conn.closed

    def _receive(self, deadline: Deadline, what: str) -> tuple[dict[str, Any], dict[str, NDArray[np.float64]]]:
        remaining = deadline.remaining()
        if remaining <= 0 or not self.conn.poll(min(remaining, 1e6)):
            self.kill()
            raise PolicyTimeout(
                f"policy {self.name!r} did not finish within the episode timeout of {deadline.seconds:g} s "
                f"(stopped during {what}); raise --episode-timeout if it needs longer"
            )
        try:
            data = self.conn.recv_bytes(MAX_REPLY_BYTES)
        except (EOFError, OSError):
            self.process.join(5)
            code = self.process.exitcode
            how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
            self.kill()
            if code is not None and -code in (signal.SIGXCPU, signal.SIGKILL) and self.cpu_exhausted:
                raise PolicyError(f"policy {self.name!r} {self.limits.cpu_message()} (stopped during {what})") from None
            raise PolicyError(f"the process of policy {self.name!r} ended during {what} ({how})") from None
        try:
            header, arrays = unpack(data)
        except (ValueError, TypeError, UnicodeDecodeError, json.JSONDecodeError) as err:
            self.kill()
            raise PolicyError(f"the process of policy {self.name!r} sent a malformed reply ({err})") from None
        if "error" in header:
            raise PolicyError(str(header["error"]))
        if "fingerprint" in header and self.fingerprint is not None:  # it imported more of its own code
            self.fingerprint = str(header["fingerprint"])
        return header, arrays

    def handshake(self, deadline: Deadline) -> str:
        """Wait for the import; return the module's fingerprint.

        Raises:
            PolicyError: if the import failed, hung past the deadline or ended the process.
        """
        if self.fingerprint is None:
            header, _ = self._receive(deadline, "the import of its module")
            self.fingerprint = str(header.get("fingerprint"))
            self.landlock_abi = int(header.get("landlock_abi", 0))
            self.missing = [str(m) for m in header.get("missing", [])]
        return self.fingerprint

    @property
    def cpu_used(self) -> float:
        """CPU seconds the process has used so far (kept after it ends)."""
        if self.process.pid is not None and self.process.exitcode is None:
            self._cpu_used = cpu_seconds_used(self.process.pid)
        return getattr(self, "_cpu_used", 0.0)

    @property
    def cpu_exhausted(self) -> bool:
        return self.cpu_used >= self.limits.cpu_seconds - 1.0

    def request(self, op: str, payload: Any, deadline: Deadline) -> dict[str, NDArray[np.float64]]:
        """Send one request and wait for its reply's arrays."""
        try:
            self.conn.send((op, payload))
        except (OSError, ValueError):  # the process is gone: its reply (EOF) says how
            pass
        return self._receive(deadline, f"{op}()")[1]

    def kill(self) -> None:
        """Stop the process and every process it started, at once; delete its scratch folder."""
        self.cpu_used  # noqa: B018  (read while the process can still be read)
        if self.process.pid is not None and not self._killed:
            # exitcode is None: not reaped yet, so the pid is still the host's own.
            kill_tree(self.process.pid, alive=self.process.exitcode is None)
            self._killed = True
        self.process.join(5)
        self.conn.close()
        shutil.rmtree(self.scratch, ignore_errors=True)
        if _HOSTS.get((self.name, self.limits)) is self:
            del _HOSTS[(self.name, self.limits)]

    def close(self) -> None:
        """Stop the process and everything it started (a policy is given no chance to linger)."""
        self.kill()


#: One host per policy, its limits and process, reused across episodes (the module is imported once).
_HOSTS: dict[tuple[str, PolicyLimits], PolicyHost] = {}


def host_for(name: str, deadline: Deadline, limits: PolicyLimits | None = None) -> PolicyHost:
    """The (cached) live host of ``name``, started and imported if needed.

    A host that has used half its CPU limit is replaced first, so that every episode has at
    least half of it.
    """
    limits = limits or PolicyLimits()
    host = _HOSTS.get((name, limits))
    if host is not None and host.alive and host.cpu_used > limits.cpu_seconds / 2:
        host.close()
        host = None
    if host is None or not host.alive:
        # Whatever envs earlier episodes left for the cycle collector go now, before the fork copies them.
        gc.collect()
        host = _HOSTS[(name, limits)] = PolicyHost(name, limits)
    host.handshake(deadline)
    return host


def close_hosts() -> None:
    """Stop every host this process started (and delete their scratch folders)."""
    for host in list(_HOSTS.values()):
        host.close()


def remove_scratch(owner_pid: int) -> None:
    """Delete the scratch folders of the hosts that process ``owner_pid`` started (once it is gone)."""
    for path in glob.glob(os.path.join(tempfile.gettempdir(), f"{SCRATCH_PREFIX}{int(owner_pid)}-*")):
        shutil.rmtree(path, ignore_errors=True)


# Registered after multiprocessing's own exit hook, so it runs first: that hook joins every
# child process, which would wait for ever on a host still waiting for requests.
atexit.register(close_hosts)


class RemotePolicy:
    """A policy in a :class:`PolicyHost`, behind the policy protocol, for the evaluator's rollout.

    Args:
        host: The policy's process.
        description: The env it acts in.
        deadline: When the episode must be over.
    """

    def __init__(self, host: PolicyHost, description: EnvDescription, deadline: Deadline) -> None:
        self.host, self.deadline = host, deadline
        self.agents = description.agents
        self._distribution: NDArray[np.float64] | None = None
        host.handshake(deadline)  # its first message is the import's: never read it as a reply
        host.request("build", description, deadline)

    def reset(self, seed: int | None = None) -> None:
        self.host.request("reset", seed, self.deadline)

    def act(self, observations: Mapping[str, Any]) -> dict[str, NDArray[np.float64]]:
        stacked = np.stack([np.asarray(observations[a], dtype=np.float32) for a in self.agents])
        arrays = self.host.request("act", stacked, self.deadline)
        actions = arrays.get("actions")
        if actions is None or actions.shape != (len(self.agents), 5):
            self.host.kill()
            raise PolicyError(f"the process of policy {self.host.name!r} sent actions of the wrong shape")
        self._distribution = arrays.get("distribution")
        return dict(zip(self.agents, actions, strict=True))

    def behaviour_distribution(self) -> NDArray[np.float64] | None:
        return self._distribution
