"""Helpers for the tests that start child processes and interrupt them."""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """``preexec_fn`` of a child that a test sends SIGINT: Ctrl-C back to its default.  A shell
    without job control starts its background commands with SIGINT ignored, and a child
    inherits that, so under such a launcher (``make test &``) the child would never see the
    test's Ctrl-C; what the test checks is the CLI's answer to one."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def reap(p) -> None:
    """Finalizer of a test's child started with ``start_new_session=True``: if it still runs
    (the test failed before it ended), kill its whole process group, so that no process outlives
    the test."""
    import os

    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:  # pragma: no cover - it ended in between
            pass
        p.wait()
