"""Speed of the identification library.

``arx_ms``: median time of ARX(2,2,1) on 15 000 samples. ``report_s``: identification of
three axes (roll, pitch, yaw) with the four default structures and automatic orders, plus
the full report with every figure, as ``hexagcs ident`` runs it (one worker process per
core); ``report_serial_s`` is the same work in this process, one axis after the other.
``process_s`` and ``process_differences_s``: the four default process models fitted to
the roll record with the analytic Jacobian and with forward differences (medians of three,
alternated in this process), and their ratio. ``cores_effective`` says how many of the workers' cores the machine gave at the time (a
pure-Python loop in one process against as many processes as workers). The data are
synthetic rate responses: the models (5.5) and (5.7) sampled at 60 Hz, driven by
exponential chirps (0.1–5 Hz, yaw 0.1–2 Hz) with white measurement noise.

Run: ``python benchmarks/ident_speed.py [--json] [--repeats N] [--threads N]``.
"""

from __future__ import annotations

import argparse
import os
import sys


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--repeats", type=int, default=50, help="ARX repetitions (default 50)")
    p.add_argument(
        "--threads", type=int, help="BLAS threads (default: one, as the hexagcs command sets)"
    )
    return p.parse_args(argv)


_SPIN = "import time\nt = time.perf_counter()\nfor i in range(6_000_000): pass\nprint(time.perf_counter() - t)"


def cores_effective(n: int) -> float:
    """How many of ``n`` cores this machine gives right now: a pure-Python loop timed
    alone and then in ``n`` processes at once (on a host shared with other machines the
    second core of two often gives well under a whole one)."""
    import subprocess

    def run(k: int) -> float:
        procs = [subprocess.Popen([sys.executable, "-c", _SPIN], stdout=subprocess.PIPE,
                                  text=True) for _ in range(k)]  # fmt: skip
        return max(float(p.communicate()[0]) for p in procs)

    alone = run(1)
    return n * alone / run(n)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # must precede the first numpy import to reach the BLAS library
    if args.threads:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = str(args.threads)
    else:
        from hexagcs.workers import single_threaded_blas

        single_threaded_blas()  # as the hexagcs command does
    import json
    import tempfile
    import time

    import numpy as np

    from hexagcs.ident.arx import arx
    from hexagcs.ident.batch import AxisJob, identify_axes
    from hexagcs.ident.pipeline import identify
    from hexagcs.ident.report import write_report
    from hexagcs.ident.synthetic import ROLL_RATE_TF, YAW_RATE_TF, exp_chirp, plant_data
    from hexagcs.workers import worker_count

    ts, fs = 1 / 60, 60.0
    d = plant_data(exp_chirp(0.1, 5.0, 250.0, fs, seed=0), ts, noise_std=0.002, seed=1)
    assert d.N == 15000
    arx(d.u, d.y, ts, 2, 2, 1)  # first call pays for imports and caches
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        arx(d.u, d.y, ts, 2, 2, 1)
        times.append(time.perf_counter() - t0)
    arx_ms = 1e3 * float(np.median(times))

    records = []
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        num, den = YAW_RATE_TF if axis == "yaw" else ROLL_RATE_TF
        f1 = 2.0 if axis == "yaw" else 5.0
        kw = dict(num=num, den=den, noise_std=0.002, axis=axis)
        est = plant_data(exp_chirp(0.1, f1, 200.0, fs, seed=10 + i), ts, seed=20 + i, **kw)
        val = plant_data(exp_chirp(0.1, f1, 100.0, fs, seed=30 + i), ts, seed=40 + i, **kw)
        records.append((est, val))
    from hexagcs.ident.process import procest
    from hexagcs.ident.structures import DEFAULT_PROCESS_TYPES

    est0 = records[0][0]
    proc_times: dict[str, list[float]] = {"analytic": [], "differences": []}
    for _ in range(3):
        for how, acc in proc_times.items():
            t0 = time.perf_counter()
            for kind in DEFAULT_PROCESS_TYPES:
                procest(est0.u - est0.u.mean(), est0.y - est0.y.mean(), ts, kind, jacobian=how)
            acc.append(time.perf_counter() - t0)
    proc_s = {k: float(np.median(v)) for k, v in proc_times.items()}
    # The serial baseline in the same process: identification, then the figures.
    t0 = time.perf_counter()
    results = [identify(est, validation=val, detrend=None) for est, val in records]
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        write_report(results, tmp)
        n_png = sum(1 for name in os.listdir(tmp) if name.endswith(".png"))
    t2 = time.perf_counter()
    # What `hexagcs ident CAMPAIGN --out DIR` does: one worker process per core, each
    # identifying an axis and drawing its figures (worker start-up included).
    jobs = [AxisJob(est, val) for est, val in records]
    workers = worker_count(len(jobs))
    with tempfile.TemporaryDirectory() as tmp:
        t3 = time.perf_counter()
        done = identify_axes(jobs, figures_dir=tmp, workers=workers, detrend=None)
        write_report([r for r, _ in done], tmp, figures=[f for _, f in done])
        t4 = time.perf_counter()
    cores = cores_effective(workers) if workers > 1 else 1.0
    fits = {m.name: m.fit_sim for r in results for m in r.models}
    fits_par = {m.name: m.fit_sim for r, _ in done for m in r.models}
    out = {
        "arx_ms": round(arx_ms, 3),
        "process_s": round(proc_s["analytic"], 3),
        "process_differences_s": round(proc_s["differences"], 3),
        "process_speedup": round(proc_s["differences"] / proc_s["analytic"], 2),
        "report_s": round(t4 - t3, 3),
        "workers": workers,
        "report_serial_s": round(t2 - t0, 3),
        "ident_serial_s": round(t1 - t0, 3),
        "plots_serial_s": round(t2 - t1, 3),
        "parallel_speedup": round((t2 - t0) / (t4 - t3), 2),
        "cores_effective": round(cores, 2),
        "same_models": fits.keys() == fits_par.keys()
        and all(abs(fits[k] - fits_par[k]) < 1e-6 for k in fits),
        "figures": n_png,
        "models": [m.name for r in results for m in r.models],
        "fit_sim_min": round(min(m.fit_sim for r in results for m in r.models), 2),
        "arx_samples": d.N,
        "repeats": args.repeats,
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for key, val in out.items():
            print(f"{key:>14}: {val}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
