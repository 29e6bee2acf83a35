"""Parameter upload speed: set and verify 50 parameters on hexa-sitl over UDP loopback.

Fifty float parameters (gains, limits, excitation settings; not the physics, frame or
loop rates) get new values inside their ranges; :meth:`hexagcs.params.Params.upload`
sends them (several in flight at once) and checks every PARAM_VALUE echo. The vehicle
writes its parameter file atomically after each accepted change, which is part of what
is measured. ``--json`` prints ``{"seconds", "count", "runs", "fetch_seconds"}``: the
median upload time, the parameters per upload, each run, and the time to fetch the whole
table first.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import time

from hexagcs.localsitl import LocalSitl
from hexagcs.vehicle import connect
from sitl.params import registry

COUNT = 50


def chosen() -> list:
    skip = ("SIM_", "FRAME_", "SCHED", "LOG_")
    params = [p for p in registry() if not p.integer and not p.name.startswith(skip)]
    return params[:COUNT]


async def run(repeat: int) -> dict:
    params = chosen()
    with LocalSitl(speedup=1) as sitl:
        vehicle = await connect(sitl.address, timeout=10)
        try:
            t0 = time.perf_counter()
            await vehicle.param.fetch_all()
            fetch = time.perf_counter() - t0
            runs = []
            for k in range(repeat):
                # Alternate between two points of each range so that every value changes.
                frac = 0.31 if k % 2 == 0 else 0.69
                values = {p.name: p.min + frac * (p.max - p.min) for p in params}
                t0 = time.perf_counter()
                report = await vehicle.param.upload(values)
                runs.append(time.perf_counter() - t0)
                if report.count("set") != len(params):
                    raise SystemExit(f"upload incomplete: {report.as_dict()}")
        finally:
            await vehicle.close()
    return {
        "seconds": round(statistics.median(runs), 4),
        "count": len(params),
        "runs": [round(r, 4) for r in runs],
        "fetch_seconds": round(fetch, 4),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    out = asyncio.run(run(a.repeat))
    if a.json:
        print(json.dumps(out))
    else:
        print(f"{out['count']} parameters set and verified in {out['seconds']:.3f} s (median)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
