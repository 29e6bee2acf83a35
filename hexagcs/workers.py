"""A process pool for CPU-bound ground-side work (identification, tuning, plots).

How the workers start matters on a small machine: an interpreter that imports numpy,
scipy and matplotlib takes 1.5-2.5 s of CPU, and three spawned workers cost a two-core
machine a third of an identification report before any work began.

- A caller that runs a single thread (the ``hexagcs`` command) on Linux forks its workers
  directly: they start in milliseconds with everything imported. All of them are forked
  at once, before the pool's own management thread or the caller's threads exist.
- A caller with threads (the UI's event loop, a thread pool) must not fork: the threads'
  locks would be copied in an undefined state. Its workers are forked from a fresh server
  process (``forkserver``) that imports the heavy modules once.
- Where neither exists (Windows) the workers are spawned.

The workers run single-threaded BLAS: on a small machine, several workers each spinning up
threaded BLAS only get in each other's way.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

#: What a forkserver imports before it forks workers (the heavy part of their start-up),
#: unless the caller names its own modules.
PRELOAD = ("hexagcs.ident.pipeline", "hexagcs.ident.report")


def single_threaded_blas() -> None:
    """Ask for one BLAS thread in this process (where the user has not chosen).

    Effective only before numpy is first imported, so the command line calls it first.
    Identification's problems are tall and thin (thousands of rows, a handful of columns):
    threaded BLAS gains nothing on them, and its spinning threads take the cores from the
    worker processes and the SITL (measured: ARX 1.4 ms against 2.1 ms with two threads,
    the report 9.5 s against 11.6 s on two cores).
    """
    for var in _BLAS_THREAD_VARS:
        os.environ.setdefault(var, "1")


def worker_count(n_jobs: int, limit: int | None = None) -> int:
    """Workers worth starting for ``n_jobs`` independent jobs: at most one per core."""
    cores = os.cpu_count() or 1
    return max(1, min(n_jobs, cores, limit or cores))


def start_method() -> str:
    """The start method :func:`cpu_pool` uses from this thread now (see the module doc)."""
    methods = multiprocessing.get_all_start_methods()
    if sys.platform == "linux" and "fork" in methods and threading.active_count() == 1:
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


def cpu_pool(
    n_jobs: int,
    limit: int | None = None,
    one_each: bool = False,
    preload: Sequence[str] = PRELOAD,
) -> ProcessPoolExecutor:
    """A pool sized by :func:`worker_count`, its workers on one BLAS thread.

    With ``one_each`` every job gets its own worker even beyond the cores: for a few long
    jobs of unequal length (three axes on two cores, one of them twice the others) the
    operating system then shares the cores out, where a pool of two would leave one idle
    while the last job runs alone. ``preload`` names the modules a forkserver imports for
    its workers (read by the first forkserver pool of the process).

    The environment variables must be in place before a worker imports numpy, so they are
    set in this process (only where the user has not chosen) and inherited.
    """
    single_threaded_blas()
    workers = max(1, n_jobs) if one_each else worker_count(n_jobs, limit)
    method = start_method()
    if method != "fork":
        _start_resource_tracker()
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(list(preload))
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    if method == "fork":
        # A fork pool forks every worker at its first task; do it now, while this
        # process still runs one thread (the caller may start threads next).
        pool.submit(int).result()
    return pool


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker, which a forkserver or spawned workers
    need, also where ``sys.stderr`` has no file descriptor: the tracker hands its child
    stderr's, and a Textual app (``hexagcs fly``) replaces stderr by a capture whose
    descriptor is -1, which fails the start ("bad value(s) in fds_to_keep"). Its output
    then goes where that stderr's went: nowhere."""
    from multiprocessing import resource_tracker

    try:
        usable = sys.stderr is not None and sys.stderr.fileno() >= 0
    except (AttributeError, OSError, ValueError):
        usable = False
    if usable:
        resource_tracker.ensure_running()
        return
    saved = sys.stderr
    with open(os.devnull, "w") as null:
        sys.stderr = null
        try:
            resource_tracker.ensure_running()
        finally:
            sys.stderr = saved
