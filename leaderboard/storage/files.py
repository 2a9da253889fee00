"""Atomic file replacement (the one place where the leaderboard writes whole files), and the
lock that keeps two runs out of one output folder.

A reader of a file written here sees either its old content or its complete new content,
never a mixture: the new content goes to a temporary file in the same directory (so the
rename cannot cross file systems), is flushed and fsync'ed, and then ``os.replace`` swaps it
in, which POSIX and Windows both make atomic. The directory is fsync'ed afterwards where
the platform allows it, so that the rename itself survives a crash.

:func:`folder_lock` holds an exclusive lock on ``FOLDER/.lock`` (``flock`` on POSIX,
``msvcrt.locking`` on Windows) for as long as a run writes into the folder; the operating
system drops it when the process ends, however it ends, so a killed run never leaves a
stale lock behind.
"""

from __future__ import annotations

import os
import secrets
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["FolderInUse", "atomic_write_bytes", "atomic_write_text", "folder_lock"]

LOCK_NAME = ".lock"


class FolderInUse(RuntimeError):
    """Another process holds the lock of an output folder.

    Attributes:
        folder: the folder.
        holder: what the lock file says about its holder (its process id), if anything.
    """

    def __init__(self, folder: Path, holder: str) -> None:
        who = f"process {holder}" if holder else "another process"
        super().__init__(
            f"{folder} is in use by {who}, another run writing there; wait for it or choose another folder"
        )
        self.folder = folder
        self.holder = holder


def _try_lock(fd: int) -> bool:
    # A platform test mypy understands: each branch is checked only on its own platform.
    if sys.platform == "win32":
        import msvcrt

        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        return True
    import fcntl

    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


@contextmanager
def folder_lock(folder: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold the exclusive lock of ``folder`` (created if needed) for the ``with`` block.

    Raises:
        FolderInUse: if another process holds it.
        OSError: if the folder cannot be created or written.
    """
    target = Path(folder)
    target.mkdir(parents=True, exist_ok=True)
    fd = os.open(target / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        if not _try_lock(fd):
            try:
                holder = os.read(fd, 64).decode("ascii", "replace").strip()
            except OSError:  # Windows refuses to read a region another process locked
                holder = ""
            raise FolderInUse(target, holder)
        os.ftruncate(fd, 0)
        _write_all(fd, f"{os.getpid()}\n".encode())
        yield target
    finally:
        os.close(fd)  # releases the lock


def _write_all(fd: int, data: bytes) -> None:
    """Writes every byte of ``data`` to ``fd`` (``os.write`` may write fewer)."""
    view = memoryview(data)
    while view:
        written = os.write(fd, view)
        view = view[written:]


def _fsync_directory(directory: Path) -> None:
    # Directories cannot be opened for fsync on Windows; there the rename is already durable
    # enough for our purposes, so the failure is ignored.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Replaces the file at ``path`` with ``data`` atomically, creating parent directories.

    If anything fails before the final rename, the old file (if any) is left untouched and
    the temporary file is removed.

    Args:
        path: destination file.
        data: the complete new content.

    Returns:
        The destination as a ``Path``.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"data must be bytes, got {type(data).__name__}")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    # Created with mode 0o666 so the umask applies, as for a file opened normally; an
    # existing file keeps its own mode.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    try:
        try:
            _write_all(fd, bytes(data))
            os.fsync(fd)
        finally:
            os.close(fd)
        if target.exists():
            os.chmod(tmp, target.stat().st_mode & 0o7777)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_directory(target.parent)
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Replaces the file at ``path`` with ``text`` atomically (see :func:`atomic_write_bytes`).

    Newlines are written as given (``"\\n"``), whatever the platform.

    Args:
        path: destination file.
        text: the complete new content.
        encoding: text encoding.

    Returns:
        The destination as a ``Path``.
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be str, got {type(text).__name__}")
    return atomic_write_bytes(path, text.encode(encoding))
