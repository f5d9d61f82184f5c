"""HiGHS instances for the whole package: one thread count for HiGHS's global scheduler, and
the licence banner kept off stdout (:func:`new_highs`).  Its own module so that every
formulation module that builds a HiGHS model (the exact solve, the window moves) imports it
without importing the others."""

from __future__ import annotations

from .._stdout import quiet_stdout

__all__ = ["new_highs", "set_threads"]

_BANNER_SHOWN = False
_SCHEDULER_THREADS = None  # the thread count HiGHS's global scheduler was last set up for


def set_threads(h, threads) -> None:
    """Give ``h`` the thread count ``threads`` (None or 0: HiGHS's default).  HiGHS has one
    global task scheduler per process and refuses to run ("Not Set") an instance whose
    ``threads`` differs from the scheduler's, so the scheduler is reset whenever the count
    changes; every instance of the package goes through here."""
    global _SCHEDULER_THREADS
    t = int(threads or 0)
    if _SCHEDULER_THREADS != t:
        h.resetGlobalScheduler(True)
        _SCHEDULER_THREADS = t
    h.setOptionValue("threads", t)


def new_highs(threads=None):
    """A ``highspy.Highs`` instance with ``threads`` (:func:`set_threads`); the first one's
    licence banner (which HiGHS prints to the C-level stdout on construction, ahead of any
    ``output_flag``) is kept out of stdout so that ``optuav solve --json`` prints pure JSON."""
    h = _new_highs()
    set_threads(h, threads)
    return h


def _new_highs():
    global _BANNER_SHOWN
    import highspy

    if _BANNER_SHOWN:
        return highspy.Highs()
    with quiet_stdout(to="devnull"):
        h = highspy.Highs()
    _BANNER_SHOWN = True
    return h
