"""Run independent tasks of a sweep serially, on local processes, or on a Dask cluster.

A sweep (:func:`optuav.compare.compare` over many scenarios and planners, the random suite,
the initial states of the paper's Example 3) is a list of independent tasks ``fn(task)``.
:func:`run_tasks` runs them

* in this process (``jobs=1``, the default),
* on ``jobs`` local worker processes (:class:`concurrent.futures.ProcessPoolExecutor`,
  started with ``spawn`` so that no solver thread state is forked), or
* on a Dask distributed cluster (``scheduler`` = an address such as
  ``"tcp://10.0.0.5:8786"``, or a ``distributed.Client``), which needs the optional extra
  ``pip install optuav[dask]``.  The workers must have optuav installed; the tasks and
  their results travel pickled.

Results come back in task order whatever the order of completion, so a parallel run gives
the same list as a serial one.  A tqdm progress bar (on stderr) counts finished tasks.

Local workers end when their parent process ends, however it ends (``kill -9`` included):
on Linux the kernel sends them SIGKILL (``prctl(PR_SET_PDEATHSIG)``), and everywhere a
daemon thread in each worker polls its parent's pid and exits when it changes.  With the
workers gone, multiprocessing's resource tracker ends too (its pipe closes).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Callable, Iterable

from ..errors import OptuavError

__all__ = ["run_tasks", "dask_client", "resolve_jobs"]


def resolve_jobs(jobs: int | None) -> int:
    """The number of local workers: ``jobs`` itself, or every CPU for ``None``/``0``/negative
    (``-1`` = all CPUs, ``-2`` = all but one, as in joblib)."""
    cpus = os.cpu_count() or 1
    if jobs is None or jobs == 0:
        return cpus
    if not isinstance(jobs, int):
        raise OptuavError(f"jobs must be an integer, got {jobs!r}")
    if jobs < 0:
        return max(1, cpus + 1 + jobs)
    return jobs


def dask_client(scheduler: Any):
    """A ``distributed.Client`` for ``scheduler`` (an address string or a Client), and whether
    the caller owns it (must close it).

    Raises
    ------
    OptuavError
        When dask.distributed is not installed or the scheduler cannot be reached.
    """
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - depends on the environment
        raise OptuavError("--scheduler needs Dask: pip install 'optuav[dask]' (dask[distributed])") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if hasattr(scheduler, "scheduler_address"):  # a LocalCluster or another cluster object
        return Client(scheduler), True
    try:
        return Client(str(scheduler), timeout="10s"), True
    except (OSError, TimeoutError) as exc:
        raise OptuavError(f"scheduler {scheduler!r}: cannot connect ({exc})") from None


def _bar(total: int, progress: bool, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=not progress, leave=False, dynamic_ncols=True)


def run_tasks(
    fn: Callable[[Any], Any],
    tasks: Iterable[Any],
    *,
    jobs: int | None = 1,
    scheduler: Any = None,
    progress: bool = False,
    desc: str = "tasks",
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """``[fn(t) for t in tasks]``, serially, on local processes or on a Dask cluster.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled by reference for processes and Dask).
    tasks : iterable
        Picklable task arguments.
    jobs : int, optional
        Local worker processes (1: run here; None/0/-1: every CPU).  Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        Run on this Dask cluster instead.
    progress : bool
        Show a tqdm bar on stderr.
    desc : str
        The bar's label.
    on_result : callable, optional
        ``on_result(j, result)`` in this process as soon as task ``j`` finishes (e.g. to
        commit it to a results store), in the order tasks finish.

    Returns
    -------
    list
        The results, in the order of ``tasks``.

    Notes
    -----
    On ``KeyboardInterrupt`` the pending tasks are cancelled and the worker processes ended
    at once (not after their current task); the results already handed to ``on_result``
    are kept, and the interrupt propagates.

    Examples
    --------
    >>> run_tasks(abs, [-1, 2, -3])
    [1, 2, 3]
    """
    tasks = list(tasks)
    out: list[Any] = [None] * len(tasks)

    def done(j, value):
        out[j] = value
        if on_result is not None:
            on_result(j, value)

    n = None if scheduler is not None else min(resolve_jobs(jobs), max(len(tasks), 1))
    if n is None:
        _run_dask(fn, tasks, scheduler, done, _bar(len(tasks), progress, desc))
    elif n <= 1:
        with _bar(len(tasks), progress, desc) as bar:
            for j, t in enumerate(tasks):
                done(j, fn(t))
                bar.update(1)
    else:
        _run_local(fn, tasks, n, done, _bar(len(tasks), progress, desc))
    return out


def _run_dask(fn, tasks: list, scheduler: Any, done: Callable[[int, Any], None], bar) -> None:
    """The tasks on a Dask cluster, ``done(j, result)`` as each finishes; Ctrl-C cancels them."""
    client, owned = dask_client(scheduler)
    futures = []
    try:
        from distributed import as_completed as dask_completed

        futures = client.map(fn, tasks, pure=False)
        index = {f.key: j for j, f in enumerate(futures)}
        with bar:
            for fut in dask_completed(futures):
                done(index[fut.key], fut.result())
                bar.update(1)
    except KeyboardInterrupt:
        client.cancel(futures)
        raise
    finally:
        if owned:
            client.close()


def _run_local(fn, tasks: list, n: int, done: Callable[[int, Any], None], bar) -> None:
    """The tasks on ``n`` spawned worker processes that end with this one; on any exception
    (Ctrl-C included) the pending tasks are cancelled and the workers ended at once."""
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(), _PDEATHSIG))
    try:
        with bar:
            futures = {pool.submit(fn, t): j for j, t in enumerate(tasks)}
            for fut in as_completed(futures):
                done(futures[fut], fut.result())
                bar.update(1)
    except BaseException:
        _end_pool(pool)
        raise
    pool.shutdown(wait=True)


_PDEATHSIG = True  # arm PR_SET_PDEATHSIG in local workers (Linux); the pid watch runs always
_WATCH_INTERVAL_S = 0.5
_PR_SET_PDEATHSIG = 1


def _worker_init(parent: int, pdeathsig: bool = True) -> None:
    """A local worker's start: leave Ctrl-C to the parent, which ends the workers (no
    traceback from each), and end with the parent however it ends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if pdeathsig and sys.platform.startswith("linux"):
        _set_pdeathsig()
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent, _WATCH_INTERVAL_S), daemon=True, name="optuav-parent-watch").start()


def _set_pdeathsig() -> bool:
    """Ask Linux to SIGKILL this process when its parent ends; whether it was armed."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):  # no C library or no prctl: the pid watch remains
        return False


def _watch_parent(parent: int, interval: float, exit_now: Callable[[int], Any] = os._exit) -> None:
    """Poll the parent's pid every ``interval`` seconds; exit at once when it changes (the
    parent ended and this process was handed to another)."""
    while os.getppid() == parent:
        time.sleep(interval)
    exit_now(1)


def _end_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what is pending and end the worker processes now (an interrupt must not wait
    for a long task to finish)."""
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=2)
        if p.is_alive():
            p.kill()
    # the pool's manager thread closes its wake-up pipe as it ends; CPython's exit hook would
    # write to it and can race with that close (EBADF, a traceback at exit): take it off the hook
    import concurrent.futures.process as _cfp

    manager = getattr(pool, "_executor_manager_thread", None)
    if manager is not None:
        _cfp._threads_wakeups.pop(manager, None)
