"""The one stdout silencer: keep C-level output (solver banners) off stdout, so that
``--json`` and table output stay machine-readable.  Used by the formulation's HiGHS factory
and by the reports and the CLI."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys

__all__ = ["quiet_stdout"]


def _c_flush() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - non-POSIX libc
        pass


@contextlib.contextmanager
def quiet_stdout(active: bool = True, *, to: str = "stderr"):
    """Send everything written to stdout (C-level writes included) to stderr (``to="stderr"``)
    or discard it (``to="devnull"``) inside the block."""
    if not active:
        yield
        return
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # pragma: no cover - no usable file descriptor 1
        yield
        return
    sink = None
    try:
        if to == "devnull":
            sink = open(os.devnull, "w")
            os.dup2(sink.fileno(), 1)
        else:
            os.dup2(2, 1)
        with contextlib.redirect_stdout(sys.stderr if sink is None else sink):
            yield
    finally:
        sys.stdout.flush()
        _c_flush()
        os.dup2(saved, 1)
        os.close(saved)
        if sink is not None:
            sink.close()
