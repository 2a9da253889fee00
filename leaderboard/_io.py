"""Atomic file replacement, the one place where the leaderboard writes whole files.

A reader of a file written here sees either its old content or its complete new content,
never a mixture: the new content goes to a temporary file in the same directory (so the
rename cannot cross file systems), is flushed and fsync'ed, and then ``os.replace`` swaps it
in, which POSIX and Windows both make atomic. The directory is fsync'ed afterwards where
the platform allows it, so that the rename itself survives a crash.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text"]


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
