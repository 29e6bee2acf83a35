"""Where the draws fly: local worker processes by default, a Dask cluster on request.

Draws go out in chunks (contiguous index ranges). A chunk of a few dozen 20 s flights is
about a second of work, so sending it, scheduling it and collecting its rows costs well
under 1 % of it on either executor; :func:`chunk_size` keeps every worker several chunks
deep so the last ones do not leave cores idle. Each draw depends only on (seed, index)
(:mod:`hexagcs.robust.draws`), and rows are put back in index order, so the result is the
same whatever the chunking and wherever the chunks ran.

Dask is an optional extra (``pip install 'hexagcs[cluster]'``), imported only when
``scheduler`` is given.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hexagcs.errors import SchedulerError, UsageError
from hexagcs.robust.flight import DEFAULT_PLAN, FlightPlan, fly_chunk
from hexagcs.robust.spec import VaryItem

#: Most draws one run flies: every row is kept in memory (a few kB each) until the summary,
#: so a run is bounded before it starts rather than growing until the machine kills it.
MAX_SAMPLES = 100_000
MIN_CHUNK = 8
MAX_CHUNK = 64
CHUNKS_PER_WORKER = 6


def chunk_size(n: int, workers: int) -> int:
    """Draws per chunk: about ``CHUNKS_PER_WORKER`` chunks per worker, within limits."""
    return max(MIN_CHUNK, min(MAX_CHUNK, math.ceil(n / max(1, workers * CHUNKS_PER_WORKER))))


def chunks(n: int, size: int) -> list[range]:
    return [range(a, min(a + size, n)) for a in range(0, n, size)]


def _timed_chunk(base, items, seed, indices, plan) -> tuple[list[dict[str, Any]], float]:
    t0 = time.perf_counter()
    rows = fly_chunk(base, items, seed, list(indices), plan)
    return rows, time.perf_counter() - t0


@dataclass
class RunStats:
    """How the run went: executor, workers, chunks and where the time went."""

    executor: str
    workers: int
    chunk: int
    chunks: int
    wall_s: float
    busy_s: float  # time spent flying inside the chunks, summed over workers

    @property
    def overhead_share(self) -> float:
        """Share of the workers' time not spent flying (start-up, scheduling, transfer)."""
        total = self.wall_s * self.workers
        return max(0.0, 1.0 - self.busy_s / total) if total > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "executor": self.executor,
            "workers": self.workers,
            "chunk": self.chunk,
            "chunks": self.chunks,
            "wall_s": self.wall_s,
            "busy_s": self.busy_s,
            "overhead_share": self.overhead_share,
        }


def _warm_up() -> None:
    """Compile (or load) the batched kernel here, before any worker is forked: forked
    workers then start with it, instead of each loading it again."""
    fly_chunk({}, [], 0, [0], FlightPlan(duration_s=4.0, step_s=0.3, gap_s=0.2, pulse_s=0.1))


def run_local(base, items, seed, n, plan, jobs=None, chunk=None, progress=None):
    """Fly draws ``0..n-1`` on local worker processes (one per core by default)."""
    import os

    from hexagcs.workers import cpu_pool, worker_count

    workers = worker_count(n, jobs or os.cpu_count())
    size = chunk or chunk_size(n, workers)
    parts = chunks(n, size)
    _warm_up()
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    busy = 0.0
    if workers == 1:
        for part in parts:
            r, dt = _timed_chunk(base, items, seed, part, plan)
            rows += r
            busy += dt
            if progress:
                progress(len(rows), n)
    else:
        with cpu_pool(len(parts), limit=workers, preload=(__name__,)) as pool:
            futures = [pool.submit(_timed_chunk, base, items, seed, p, plan) for p in parts]
            for fut in futures:
                r, dt = fut.result()
                rows += r
                busy += dt
                if progress:
                    progress(len(rows), n)
    wall = time.perf_counter() - t0
    return rows, RunStats("local", workers, size, len(parts), wall, busy)


SCHEDULER_TIMEOUT_S = 10.0


def probe_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT_S) -> None:
    """Return when a Dask scheduler answers at ``address``; :class:`SchedulerError` at once
    when nothing listens there, within ``timeout`` when what listens never finishes Dask's
    handshake or answers something else (an HTTP server, say).

    ``Client(address, timeout=...)`` retries a refused connection until its timeout, twice,
    and its timeout does not cover the handshake: a server that accepts and stays silent
    holds it for minutes, and one that answers text has its first bytes read as a frame
    length. A plain TCP connection first, then Dask's own handshake under one deadline.
    """
    import asyncio
    import socket

    from distributed.comm import connect
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, loc = parse_address(address)
        host, port = parse_host_port(loc) if scheme in ("tcp", "tls") else (None, None)
    except ValueError as exc:
        raise UsageError(f"--scheduler {address}: {exc}") from None
    if host is not None:
        try:
            socket.create_connection((host, port), timeout=timeout).close()
        except OSError as exc:
            raise SchedulerError(
                f"cannot reach the Dask scheduler {address}: {exc.strerror or exc} "
                "(is `dask scheduler` running there?)"
            ) from None

    async def handshake() -> None:
        comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
        await comm.close()

    try:
        asyncio.run(handshake())
    except TimeoutError:
        raise SchedulerError(
            f"{address} accepted the connection but gave no Dask handshake within "
            f"{timeout:g} s: not a Dask scheduler, or one too busy to answer"
        ) from None
    except Exception as exc:  # anything a stranger's bytes make of Dask's protocol reader
        raise SchedulerError(
            f"{address} is not a Dask scheduler: its answer is not Dask's protocol "
            f"({type(exc).__name__})"
        ) from None


def run_dask(base, items, seed, n, plan, scheduler, chunk=None, progress=None):
    """Fly draws ``0..n-1`` on the Dask cluster at ``scheduler`` (an address or a Client)."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UsageError("--scheduler needs Dask: pip install 'hexagcs[cluster]'") from None
    own = not isinstance(scheduler, Client)
    if own:
        probe_scheduler(scheduler)
    try:
        client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S) if own else scheduler
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from exc
    try:
        workers = max(
            1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
        )
        size = chunk or chunk_size(n, workers)
        parts = chunks(n, size)
        t0 = time.perf_counter()
        futures = client.map(
            _timed_chunk,
            [base] * len(parts),
            [items] * len(parts),
            [seed] * len(parts),
            parts,
            [plan] * len(parts),
            pure=False,
        )
        results: dict[int, tuple] = {}
        index = {f.key: i for i, f in enumerate(futures)}
        done = 0
        for fut in as_completed(futures):
            results[index[fut.key]] = fut.result()
            done += len(parts[index[fut.key]])
            if progress:
                progress(done, n)
        wall = time.perf_counter() - t0
    finally:
        if own:
            client.close()
    rows = [row for i in range(len(parts)) for row in results[i][0]]
    busy = sum(results[i][1] for i in range(len(parts)))
    return rows, RunStats("dask", workers, size, len(parts), wall, busy)


def check_samples(n: int) -> None:
    """UsageError unless ``1 <= n <=`` :data:`MAX_SAMPLES`."""
    if not 1 <= n <= MAX_SAMPLES:
        raise UsageError(
            f"--samples {n}: must be from 1 to {MAX_SAMPLES} (split a larger study into runs "
            "with other --seed values)"
        )


def run_draws(
    base: Mapping[str, float],
    items: Sequence[VaryItem],
    seed: int,
    n: int,
    plan: FlightPlan = DEFAULT_PLAN,
    scheduler=None,
    jobs: int | None = None,
    chunk: int | None = None,
    progress=None,
) -> tuple[list[dict[str, Any]], RunStats]:
    """Fly draws ``0..n-1`` of run ``seed``; rows in index order and how the run went."""
    check_samples(n)
    if scheduler is not None:
        return run_dask(base, items, seed, n, plan, scheduler, chunk, progress)
    return run_local(base, items, seed, n, plan, jobs, chunk, progress)
