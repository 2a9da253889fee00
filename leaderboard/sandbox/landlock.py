"""Linux Landlock, through its three system calls, for the process a third-party policy runs in.

:func:`restrict` confines the calling process (and everything it starts later) to reading
the folders it is given and writing one scratch folder; on a kernel whose Landlock ABI is
6 or more it also cannot signal, or connect to the abstract unix sockets of, any process
outside its domain, and from ABI 4 it can neither bind nor connect a TCP socket. Landlock's
ptrace rule (every ABI) refuses it ``/proc/<pid>/mem`` of any process outside its domain,
even where it runs as root. :func:`abi` says which ABI the kernel offers (0: none);
``SPIN_BENCH_LANDLOCK_ABI=K`` in the environment caps it at ``K``, so that the paths of older
kernels can be tried on a newer one (``0`` pretends there is no Landlock at all).

Rights handled per ABI (kernel ``Documentation/userspace-api/landlock.rst``): the file
rights of ABI 1, ``REFER`` from 2, ``TRUNCATE`` from 3, ``IOCTL_DEV`` from 5; TCP bind and
connect from 4; the ``scoped`` signal and abstract-socket rules from 6.
"""

from __future__ import annotations

import ctypes
import os
import platform
from collections.abc import Iterable
from dataclasses import dataclass

__all__ = ["ABI_ENV", "LandlockStatus", "abi", "missing_protections", "restrict"]

#: The environment variable that caps the ABI used (``0``: behave as if Landlock were absent).
ABI_ENV = "SPIN_BENCH_LANDLOCK_ABI"
#: create_ruleset, add_rule, restrict_self: the same numbers on x86_64 and aarch64.
_SYSCALLS = {"x86_64": (444, 445, 446), "aarch64": (444, 445, 446), "arm64": (444, 445, 446)}
_CREATE_RULESET_VERSION = 1
_RULE_PATH_BENEATH = 1
_PR_SET_NO_NEW_PRIVS = 38

_EXECUTE, _WRITE_FILE, _READ_FILE, _READ_DIR = 1 << 0, 1 << 1, 1 << 2, 1 << 3
_REMOVE_DIR, _REMOVE_FILE, _MAKE_CHAR, _MAKE_DIR = 1 << 4, 1 << 5, 1 << 6, 1 << 7
_MAKE_REG, _MAKE_SOCK, _MAKE_FIFO, _MAKE_BLOCK, _MAKE_SYM = 1 << 8, 1 << 9, 1 << 10, 1 << 11, 1 << 12
_REFER, _TRUNCATE, _IOCTL_DEV = 1 << 13, 1 << 14, 1 << 15
_NET_BIND_TCP, _NET_CONNECT_TCP = 1 << 0, 1 << 1
_SCOPE_ABSTRACT_UNIX_SOCKET, _SCOPE_SIGNAL = 1 << 0, 1 << 1

_FS_ABI1 = (1 << 13) - 1  # EXECUTE … MAKE_SYM
_READ = _EXECUTE | _READ_FILE | _READ_DIR
_WRITE = _WRITE_FILE | _REMOVE_DIR | _REMOVE_FILE | _MAKE_DIR | _MAKE_REG | _MAKE_SOCK | _MAKE_FIFO | _MAKE_SYM


class _RulesetAttr(ctypes.Structure):
    _fields_ = [
        ("handled_access_fs", ctypes.c_uint64),
        ("handled_access_net", ctypes.c_uint64),
        ("scoped", ctypes.c_uint64),
    ]


class _PathBeneathAttr(ctypes.Structure):
    _pack_ = 1  # __attribute__((packed)): 12 bytes
    _fields_ = [("allowed_access", ctypes.c_uint64), ("parent_fd", ctypes.c_int32)]


#: What each ABI level adds, as the run reports it when the kernel lacks it.
PROTECTIONS: dict[int, str] = {
    1: "file-system confinement (read-only environment, one writable scratch folder) and no ptrace or "
    "/proc/<pid>/mem of processes outside the sandbox",
    2: "no linking or renaming files across folders",
    3: "no truncating files outside the scratch folder",
    4: "no TCP bind or connect",
    5: "no ioctl on devices opened in the sandbox",
    6: "no signals to, or abstract unix sockets of, processes outside the sandbox",
}
#: The highest ABI whose rights :func:`restrict` uses.
FULL_ABI = max(PROTECTIONS)


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(None, use_errno=True)


def _kernel_abi() -> int:
    numbers = _SYSCALLS.get(platform.machine())
    if numbers is None or not platform.system() == "Linux":
        return 0
    libc = _libc()
    libc.syscall.restype = ctypes.c_long
    version = libc.syscall(
        ctypes.c_long(numbers[0]), None, ctypes.c_size_t(0), ctypes.c_uint32(_CREATE_RULESET_VERSION)
    )
    return max(int(version), 0)


def abi() -> int:
    """The Landlock ABI this process will use: the kernel's, capped by ``SPIN_BENCH_LANDLOCK_ABI``.

    Raises:
        ValueError: if ``SPIN_BENCH_LANDLOCK_ABI`` is not an integer >= 0.
    """
    found = _kernel_abi()
    cap = os.environ.get(ABI_ENV)
    if cap is None:
        return found
    if not cap.strip().isdigit():
        raise ValueError(f"{ABI_ENV}={cap!r} is invalid: expected an integer >= 0")
    return min(found, int(cap))


def missing_protections(level: int) -> list[str]:
    """What the sandbox cannot enforce at Landlock ABI ``level`` (empty from :data:`FULL_ABI` on)."""
    return [f"ABI {k}: {text}" for k, text in PROTECTIONS.items() if k > level]


@dataclass(frozen=True)
class LandlockStatus:
    """What :func:`restrict` did: the ABI used and what that ABI leaves unenforced."""

    abi: int
    missing: tuple[str, ...]

    @property
    def enforced(self) -> bool:
        return self.abi >= 1


def _add_path(ruleset: int, path: str, access: int, add_rule: int) -> None:
    try:
        fd = os.open(path, os.O_PATH | os.O_CLOEXEC)
    except OSError:  # a sys.path entry that does not exist: nothing to allow
        return
    try:
        if not os.path.isdir(path):  # a file: only the rights that apply to files
            access &= _EXECUTE | _WRITE_FILE | _READ_FILE | _TRUNCATE | _IOCTL_DEV
        attr = _PathBeneathAttr(access, fd)
        libc = _libc()
        rc = libc.syscall(
            ctypes.c_long(add_rule),
            ctypes.c_int(ruleset),
            ctypes.c_int(_RULE_PATH_BENEATH),
            ctypes.byref(attr),
            ctypes.c_uint32(0),
        )
        if rc != 0:
            err = ctypes.get_errno()
            raise OSError(err, f"landlock_add_rule({path!r}): {os.strerror(err)}")
    finally:
        os.close(fd)


def restrict(read: Iterable[str], write: Iterable[str], level: int | None = None) -> LandlockStatus:
    """Confine this process: read (and execute) ``read``, read and write ``write``, nothing else.

    Call it in a process with one thread (a freshly forked child): Landlock restricts the
    calling thread and whatever it starts afterwards. ``prctl(PR_SET_NO_NEW_PRIVS)`` comes first.

    Args:
        read: Folders and files that stay readable.
        write: Folders (and files, such as ``/dev/null``) that stay writable.
        level: The ABI to use (default :func:`abi`); 0 restricts nothing.

    Raises:
        OSError: if the kernel refuses the ruleset.
    """
    level = abi() if level is None else level
    missing = tuple(missing_protections(level))
    if level < 1:
        return LandlockStatus(0, missing)
    create, add_rule, restrict_self = _SYSCALLS[platform.machine()]
    fs = _FS_ABI1 | (_REFER if level >= 2 else 0) | (_TRUNCATE if level >= 3 else 0) | (_IOCTL_DEV if level >= 5 else 0)
    net = _NET_BIND_TCP | _NET_CONNECT_TCP if level >= 4 else 0
    scoped = _SCOPE_ABSTRACT_UNIX_SOCKET | _SCOPE_SIGNAL if level >= 6 else 0
    attr = _RulesetAttr(fs, net, scoped)
    size = 8 if level < 4 else 16 if level < 6 else 24
    libc = _libc()
    libc.syscall.restype = ctypes.c_long
    if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"prctl(PR_SET_NO_NEW_PRIVS): {os.strerror(err)}")
    ruleset = int(libc.syscall(ctypes.c_long(create), ctypes.byref(attr), ctypes.c_size_t(size), ctypes.c_uint32(0)))
    if ruleset < 0:
        err = ctypes.get_errno()
        raise OSError(err, f"landlock_create_ruleset: {os.strerror(err)}")
    try:
        writable = _READ | _WRITE | (fs & (_REFER | _TRUNCATE))
        for path in dict.fromkeys(read):
            _add_path(ruleset, path, _READ & fs, add_rule)
        for path in dict.fromkeys(write):
            _add_path(ruleset, path, writable & fs, add_rule)
        if libc.syscall(ctypes.c_long(restrict_self), ctypes.c_int(ruleset), ctypes.c_uint32(0)) != 0:
            err = ctypes.get_errno()
            raise OSError(err, f"landlock_restrict_self: {os.strerror(err)}")
    finally:
        os.close(ruleset)
    return LandlockStatus(level, missing)
