"""A process pool for CPU-bound ground-side work (identification, tuning, plots).

Workers are forked from a fresh server process (``forkserver``) rather than from the
caller: the callers may hold threads (the UI's event loop, BLAS pools) that a fork would
copy in an undefined state. The server imports numpy, scipy and matplotlib once and every
worker starts with them loaded: three spawned interpreters each importing them cost 4.5 s
of CPU on a two-core machine, a third of an identification report. Where forkserver is
missing (Windows) the workers are spawned. The workers run single-threaded BLAS: on a
small machine, several workers each spinning up threaded BLAS only get in each other's way.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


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


#: What the workers import before they are forked (the heavy part of their start-up).
PRELOAD = ("hexagcs.ident.pipeline", "hexagcs.ident.report", "hexagcs.tune.analysis")


def _context() -> multiprocessing.context.BaseContext:
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    # read when the server starts (the first pool of this process), ignored after
    ctx.set_forkserver_preload(list(PRELOAD))
    return ctx


def cpu_pool(n_jobs: int, limit: int | None = None, one_each: bool = False) -> ProcessPoolExecutor:
    """A pool sized by :func:`worker_count`, its workers on one BLAS thread.

    With ``one_each`` every job gets its own worker even beyond the cores: for a few long
    jobs of unequal length (three axes on two cores, one of them twice the others) the
    operating system then shares the cores out, where a pool of two would leave one idle
    while the last job runs alone.

    The environment variables must be in place before a worker imports numpy, so they are
    set in this process (only where the user has not chosen) and inherited.
    """
    single_threaded_blas()
    workers = max(1, n_jobs) if one_each else worker_count(n_jobs, limit)
    return ProcessPoolExecutor(max_workers=workers, mp_context=_context())
