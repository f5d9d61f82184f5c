"""Atomic file writes: a temporary file in the target's folder, flushed and fsynced, then
``os.replace`` onto the target, so that a reader sees the old file or the new one, never a
torn one, even if the writer dies.  The one writer every layer uses (scenario files, tables,
figures, the store's exports)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import OptuavError

__all__ = ["atomic_write_bytes", "atomic_write_text"]


def _new_file_mode() -> int:
    """0o666 less the process umask (what ``open(path, "w")`` would give)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically: a temporary file in the same directory,
    flushed and fsynced, then renamed over ``path`` (``os.replace``).

    The file keeps the mode of the file it replaces (a new one gets the umask's mode).

    Raises
    ------
    OptuavError
        When the directory does not exist or cannot be written (one line naming ``path``).
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise OptuavError(f"{path}: atomic_write_bytes needs bytes, got {type(data).__name__}")
    path = Path(path)
    directory = path.parent
    try:
        mode = path.stat().st_mode & 0o7777
    except OSError:
        mode = _new_file_mode()
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{path.name[:100]}.", suffix=".tmp")
    except OSError as exc:
        raise OptuavError(f"{path}: cannot write: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise OptuavError(f"{path}: cannot write: {exc.strerror or exc}") from None
        raise
    try:  # make the rename durable too (best effort: not every system opens directories)
        dfd = os.open(directory, os.O_RDONLY)
    except OSError:
        return path
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)
    return path


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """:func:`atomic_write_bytes` of ``text`` encoded (UTF-8 by default)."""
    if not isinstance(text, str):
        raise OptuavError(f"{path}: atomic_write_text needs a string, got {type(text).__name__}")
    return atomic_write_bytes(path, text.encode(encoding))
