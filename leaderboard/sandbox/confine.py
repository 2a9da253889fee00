"""The confinement of a third-party policy's process: limits, privileges, its process tree.

:func:`confine` runs first thing in the forked child that will import the policy's module
(:mod:`leaderboard.sandbox.host`), before any of the policy's code:

1. a session and process group of its own (``setsid``), and it becomes the *subreaper* of
   everything it starts, so that an orphaned grandchild stays in its tree
   (``PR_SET_CHILD_SUBREAPER``), where :func:`kill_tree` finds it;
2. every inherited file descriptor but the request pipe and stdio is closed (so the output
   folder's lock, or anything else the evaluator holds open, never reaches the policy);
3. limits (:class:`PolicyLimits`): address space (``RLIMIT_AS``: this many bytes on top of what
   the process already maps when it is forked), CPU seconds (``RLIMIT_CPU``, for the
   process's life, and one more for a process that ignores ``SIGXCPU``; the host is replaced
   once it has used half) and, for a user other than
   root, the number of processes (``RLIMIT_NPROC``, counted over the whole user: the tasks it
   has now plus the allowance);
4. numba's cache, ``TMPDIR`` and the working directory point into a private scratch folder;
5. Landlock (:mod:`leaderboard.sandbox.landlock`): read-only the Python environment,
   every ``sys.path`` entry (the policy's own folder among them), the system's libraries and
   ``/etc``, ``/proc`` and ``/sys``, ``/dev/null`` and ``/dev/urandom``; read-write the scratch
   folder only;
6. every capability is dropped (bounding set, then effective, permitted and inheritable),
   which matters when the evaluator runs as root: the policy can then neither raise its
   limits back (``CAP_SYS_RESOURCE``) nor ptrace (``CAP_SYS_PTRACE``).

:func:`kill_tree` ends a host and everything it started: it stops the host (a stopped process
forks nothing), kills its descendants found by parent links and its session, until none is
left, then the host. :func:`not_dumpable` makes an evaluator process undumpable.
"""

from __future__ import annotations

import ctypes
import os
import resource
import signal
import sys
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path

from leaderboard.sandbox import landlock

__all__ = [
    "DEFAULT_POLICY_CPU_S",
    "DEFAULT_POLICY_MEMORY",
    "DEFAULT_POLICY_PROCESSES",
    "PolicyLimits",
    "confine",
    "cpu_seconds_used",
    "format_bytes",
    "kill_tree",
    "not_dumpable",
    "readable_paths",
    "sandbox_summary",
]

GIB = 1 << 30
#: The address space a policy's process may add to what it inherits, by default.
DEFAULT_POLICY_MEMORY = 4 * GIB
#: The CPU seconds a policy's process may use over its life, by default.
DEFAULT_POLICY_CPU_S = 3600.0
#: Processes (and threads) a policy may start, beyond what its user runs already (non-root only).
DEFAULT_POLICY_PROCESSES = 64

_PR_SET_DUMPABLE = 4
_PR_CAPBSET_DROP = 24
_PR_SET_CHILD_SUBREAPER = 36
_LINUX_CAPABILITY_VERSION_3 = 0x20080522
#: Read-only system folders a Python process needs besides its own environment.
SYSTEM_READ = ("/usr", "/lib", "/lib64", "/lib32", "/bin", "/etc", "/proc", "/sys", "/dev/urandom", "/dev/random")


def format_bytes(n: int) -> str:
    """``4 GiB``, ``512 MiB``, ``1000 bytes``: the largest binary unit that divides ``n`` exactly."""
    for unit, size in (("TiB", 1 << 40), ("GiB", GIB), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size and n % size == 0:
            return f"{n // size} {unit}"
    return f"{n} bytes"


@dataclass(frozen=True)
class PolicyLimits:
    """The limits of each third-party policy's process (see the module docstring).

    Attributes:
        memory_bytes: Address space the process may add to what it inherits (``--policy-memory``).
        cpu_seconds: CPU seconds over the process's life (it is replaced after half of them).
        processes: Tasks it may start beyond its user's current ones (not enforced for root).
        isolate: Apply Landlock and drop capabilities (``False`` only for measuring their cost).
    """

    memory_bytes: int = DEFAULT_POLICY_MEMORY
    cpu_seconds: float = DEFAULT_POLICY_CPU_S
    processes: int = DEFAULT_POLICY_PROCESSES
    isolate: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.memory_bytes, int) or self.memory_bytes < 1 << 20:
            raise ValueError(f"memory_bytes={self.memory_bytes!r} is invalid: expected an integer >= 1 MiB")
        if not 0 < self.cpu_seconds < float("inf"):
            raise ValueError(f"cpu_seconds={self.cpu_seconds!r} is invalid: expected a finite number of seconds > 0")
        if not isinstance(self.processes, int) or self.processes < 1:
            raise ValueError(f"processes={self.processes!r} is invalid: expected an integer >= 1")

    def memory_message(self) -> str:
        return f"exceeded the policy memory limit of {format_bytes(self.memory_bytes)} (--policy-memory)"

    def cpu_message(self) -> str:
        return f"exceeded the policy CPU time limit of {self.cpu_seconds:g} s"


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(None, use_errno=True)


def not_dumpable() -> bool:
    """Make this process undumpable (``PR_SET_DUMPABLE 0``): no other process of its user may
    ptrace it or open its ``/proc/<pid>/mem`` (root, with ``CAP_SYS_PTRACE``, still can)."""
    if not sys.platform.startswith("linux"):
        return False
    return bool(_libc().prctl(_PR_SET_DUMPABLE, 0, 0, 0, 0) == 0)


def _vm_size() -> int:
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[0]) * resource.getpagesize()
    except (OSError, ValueError, IndexError):
        return 0


def _user_tasks(uid: int) -> int:
    """Tasks (threads included, as ``RLIMIT_NPROC`` counts them) of ``uid`` now."""
    count = 0
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                if entry.stat().st_uid == uid:
                    count += len(os.listdir(f"/proc/{entry.name}/task"))
            except OSError:
                continue
    return count


def _close_inherited(keep: set[int]) -> None:
    try:
        fds = [int(name) for name in os.listdir("/proc/self/fd")]
    except OSError:
        fds = list(range(3, 1024))
    for fd in fds:
        if fd > 2 and fd not in keep:
            try:
                os.close(fd)
            except OSError:
                pass


def _drop_capabilities() -> None:
    libc = _libc()
    for cap in range(64):
        if libc.prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0) != 0 and ctypes.get_errno() == 22:  # EINVAL: no such cap
            break
    header = (ctypes.c_uint32 * 2)(_LINUX_CAPABILITY_VERSION_3, 0)
    data = (ctypes.c_uint32 * 6)()  # two of {effective, permitted, inheritable}: all empty
    if libc.capset(header, data) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"capset: {os.strerror(err)}")


def _numba_in_scratch(scratch: str) -> None:
    """Kernels decorated from now on cache in ``scratch``; those decorated before (spin-bench's own,
    whose cache folder was chosen in the evaluator) skip a cache write the sandbox refuses."""
    import numba
    from numba.core import caching

    numba.config.CACHE_DIR = scratch  # type: ignore[attr-defined]
    save = caching.Cache.save_overload

    def save_or_skip(self: caching.Cache, sig: object, data: object) -> None:
        try:
            save(self, sig, data)
        except OSError:  # a read-only cache folder: the kernel is compiled again next time
            pass

    caching.Cache.save_overload = save_or_skip  # type: ignore[method-assign]


def readable_paths() -> list[str]:
    """What a policy's process may read: the Python environment, ``sys.path`` and the system's folders."""
    paths = [sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix]
    paths += [sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib", "purelib", "platlib")]
    paths += [os.path.abspath(p or ".") for p in sys.path]
    paths.append(str(Path(__file__).resolve().parents[2]))  # spin-bench's packages and their data
    return [p for p in dict.fromkeys([*paths, *SYSTEM_READ]) if os.path.exists(p)]


def confine(limits: PolicyLimits, scratch: str, keep_fds: set[int]) -> landlock.LandlockStatus:
    """Confine this (freshly forked, single-threaded) process; see the module docstring."""
    os.setsid()
    linux = sys.platform.startswith("linux")
    if linux:
        _libc().prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
    _close_inherited(keep_fds)
    vm = _vm_size()
    resource.setrlimit(resource.RLIMIT_AS, (vm + limits.memory_bytes, vm + limits.memory_bytes))
    cpu = int(limits.cpu_seconds + 0.999)
    # The soft limit sends SIGXCPU (which ends the process); one that ignores it is killed one
    # CPU second later.
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 1))
    if os.getuid() != 0:  # root is exempt from RLIMIT_NPROC whatever it is set to
        tasks = _user_tasks(os.getuid()) + limits.processes
        resource.setrlimit(resource.RLIMIT_NPROC, (tasks, tasks))
    os.environ["TMPDIR"] = os.environ["NUMBA_CACHE_DIR"] = scratch
    import tempfile

    tempfile.tempdir = scratch
    if "numba" in sys.modules:
        _numba_in_scratch(scratch)
    sys.dont_write_bytecode = True
    os.chdir(scratch)
    if not limits.isolate or not linux:
        return landlock.LandlockStatus(
            0, ("isolation switched off",) if linux else tuple(landlock.missing_protections(0))
        )
    status = landlock.restrict(readable_paths(), [scratch, "/dev/null"])
    _drop_capabilities()
    return status


def cpu_seconds_used(pid: int) -> float:
    """CPU seconds (user + system) process ``pid`` has used, from ``/proc/<pid>/stat``; 0 if unknown."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return 0.0


def _tree(root: int) -> set[int]:
    """Processes whose parent chain reaches ``root``, or in the session ``root`` leads."""
    parents: dict[int, int] = {}
    found: set[int] = set()
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
        except OSError:
            continue
        pid = int(entry.name)
        if fields[0] == b"Z":  # already dead, waiting for its parent to reap it
            continue
        parents[pid] = int(fields[1])
        if int(fields[3]) == root and pid != root:  # the session id
            found.add(pid)
    for pid in parents:
        seen: list[int] = []
        p = pid
        while p in parents and p not in (0, 1, root) and len(seen) < 64:
            seen.append(p)
            p = parents[p]
        if p == root and pid != root:
            found.add(pid)
    return found


def kill_tree(pid: int, alive: bool = True, rounds: int = 20) -> None:
    """Kill process ``pid`` and every process it started (see the module docstring).

    Args:
        pid: The host's process id.
        alive: Whether ``pid`` is still that process (not yet reaped); otherwise only the
            processes left in its session are killed.
        rounds: Scans for descendants at most.
    """
    if not sys.platform.startswith("linux"):
        if alive:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        return
    if alive:
        try:
            os.kill(pid, signal.SIGSTOP)
        except OSError:
            alive = False
    for _ in range(rounds):
        left = _tree(pid)
        if not left:
            break
        for p in left:
            try:
                os.kill(p, signal.SIGKILL)
            except OSError:
                pass
        time.sleep(0.001)
    if alive:
        for kill in (os.killpg, os.kill):
            try:
                kill(pid, signal.SIGKILL)
            except OSError:
                pass


def sandbox_summary(limits: PolicyLimits | None = None) -> dict[str, object]:
    """What the sandbox of third-party policies enforces here, for ``study.json`` and the run's output."""
    limits = limits or PolicyLimits()
    level = landlock.abi() if limits.isolate else 0
    return {
        "landlock_abi": level,
        "missing": landlock.missing_protections(level),
        "memory_limit": format_bytes(limits.memory_bytes),
        "cpu_limit_s": limits.cpu_seconds,
        "process_limit": limits.processes if os.getuid() != 0 else "not enforced for root",
        "root": os.getuid() == 0,
    }
