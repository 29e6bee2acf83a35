"""A process pool for CPU-bound ground-side work (identification, tuning, plots).

Fresh interpreters (``spawn``) rather than forks: the callers may hold threads (the UI's
event loop, BLAS pools) that a fork would copy in an undefined state. The workers run
single-threaded BLAS: on a small machine, several workers each spinning up threaded BLAS
only get in each other's way.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def worker_count(n_jobs: int, limit: int | None = None) -> int:
    """Workers worth starting for ``n_jobs`` independent jobs: at most one per core."""
    cores = os.cpu_count() or 1
    return max(1, min(n_jobs, cores, limit or cores))


def cpu_pool(n_jobs: int, limit: int | None = None, one_each: bool = False) -> ProcessPoolExecutor:
    """A spawn-context pool sized by :func:`worker_count`, its workers on one BLAS thread.

    With ``one_each`` every job gets its own worker even beyond the cores: for a few long
    jobs of unequal length (three axes on two cores, one of them twice the others) the
    operating system then shares the cores out, where a pool of two would leave one idle
    while the last job runs alone.

    The environment variables must be in place before a worker imports numpy, so they are
    set in this process (only where the user has not chosen) and inherited.
    """
    for var in _BLAS_THREAD_VARS:
        os.environ.setdefault(var, "1")
    workers = max(1, n_jobs) if one_each else worker_count(n_jobs, limit)
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
