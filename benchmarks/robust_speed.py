"""Monte Carlo speed of ``hexagcs robust``: draws of the 20 s robust flight per second.

Flies ``--draws`` vehicles of the default spread with Table 4.1's gains on local worker
processes (one per core), as ``hexagcs robust`` does, then the first ``--dask-draws`` of
them again both on the local processes and on a Dask LocalCluster of the same machine (one
single-threaded worker process per core) and compares the two walls. Also flies
``--single`` draws in this process one vehicle per kernel call (the unbatched baseline)
and sixteen per call, everything else alike.

Prints one JSON object: draws, flight_s_each, wall_s, draws_per_s, rtf_per_core (flight
seconds per wall second per core), cores, chunk, overhead_share (of the workers' time not
spent flying), dask_local_ratio (Dask wall over local wall on the same draws, median of
``--repeats``), single_rtf and batched_rtf (one process, one vehicle per kernel call against
sixteen, medians of ``--repeats``), and the rows' agreement across the executors.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time


def chunk_rtf(n: int, plan, batch: int) -> float:
    """Flight seconds per wall second of one chunk of ``n`` draws in this process, flown
    ``batch`` vehicles per kernel call (1: the unbatched baseline)."""
    from hexagcs.robust.flight import fly_chunk
    from hexagcs.robust.spec import load_spec

    items, _ = load_spec(None)
    t0 = time.perf_counter()
    fly_chunk({}, items, 1, range(1, n + 1), plan, batch=batch)
    return n * plan.duration_s / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print JSON only")
    ap.add_argument("--draws", type=int, default=10_000)
    ap.add_argument("--dask-draws", type=int, default=1_000)
    ap.add_argument("--single", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    from hexagcs.robust.executor import _warm_up, run_draws
    from hexagcs.robust.flight import FlightPlan
    from hexagcs.robust.spec import load_spec
    from hexagcs.workers import single_threaded_blas

    single_threaded_blas()
    items, _ = load_spec(None)
    plan = FlightPlan()
    cores = os.cpu_count() or 1
    _warm_up()
    chunk_rtf(4, plan, 1)  # one vehicle per call is another specialisation of the kernel
    single = statistics.median(chunk_rtf(args.single, plan, 1) for _ in range(args.repeats))
    batched = statistics.median(chunk_rtf(args.single, plan, 16) for _ in range(args.repeats))

    rows, stats = run_draws({}, items, args.seed, args.draws, plan)
    out = {
        "draws": args.draws,
        "flight_s_each": plan.duration_s,
        "wall_s": round(stats.wall_s, 2),
        "draws_per_s": round(args.draws / stats.wall_s, 1),
        "rtf_per_core": round(args.draws * plan.duration_s / stats.wall_s / stats.workers, 1),
        "cores": cores,
        "workers": stats.workers,
        "chunk": stats.chunk,
        "overhead_share": round(stats.overhead_share, 4),
        "single_rtf": round(single, 1),
        "batched_rtf": round(batched, 1),
    }
    if args.dask_draws > 0:
        try:
            import distributed
        except ImportError:
            out["dask_local_ratio"] = None
        else:
            n = args.dask_draws
            ratios, same = [], True
            with distributed.LocalCluster(
                n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster, distributed.Client(cluster) as client:  # fmt: skip
                client.run(_warm_up)
                for _ in range(args.repeats):
                    local_rows, local = run_draws({}, items, args.seed, n, plan)
                    dask_rows, remote = run_draws({}, items, args.seed, n, plan, scheduler=client)
                    ratios.append(remote.wall_s / local.wall_s)
                    same = same and json.dumps(local_rows) == json.dumps(dask_rows)
            out["dask_draws"] = n
            out["dask_local_ratio"] = round(statistics.median(ratios), 3)
            out["dask_local_ratio_runs"] = [round(r, 3) for r in ratios]
            out["dask_rows_identical"] = same
            out["rows_identical_to_full_run"] = json.dumps(rows[:n]) == json.dumps(local_rows)
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
