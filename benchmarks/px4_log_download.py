"""ULog download speed from PX4, per method, byte for byte against the file PX4 wrote.

Without ``--connect`` each run starts a fresh PX4 SITL (``$HEXAGCS_PX4``, its SIH
quadrotor) that logs from boot (SDLOG_MODE 1), lets it write ``--log-s`` seconds of vehicle
time, stops its logger (``px4-logger stop``: the file is then complete and no longer
grows), and downloads the largest log it lists with each method from scratch (``ftp``:
MAVFTP burst reads from ``/log/<date>/<time>.ulg``, what ``auto`` picks for PX4; ``log``:
LOG_REQUEST_DATA / LOG_DATA). Every download is compared with PX4's own file. Runs go at
each ``--speed`` (``PX4_SIM_SPEED_FACTOR``; 1 is a real vehicle's pace).

With ``--connect ADDR`` it downloads from a vehicle already running (``--log-dir``, PX4's
``DIR/log``, for the byte comparison).

``--json`` prints ``{"runs": [...], "summary": {speed: {method: median MB/s}},
"goals": {...}}`` (MB = 10⁶ bytes). The goal: MAVFTP at least 1 MB/s at every speed.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from hexagcs.errors import HexaError  # noqa: E402
from hexagcs.vehicle import connect  # noqa: E402

GOAL_MB_PER_S = 1.0


async def download(address: str, out: Path, method: str, stall_s: float) -> dict:
    vehicle = await connect(address, timeout=30)
    try:
        entries = await vehicle.logs.list()
        entry = max(entries, key=lambda e: e.size)
        t0 = time.monotonic()
        try:
            result = await vehicle.logs.download(
                entry.id, out, method=method, resume=False, entry=entry, stall_timeout=stall_s
            )
        except HexaError as exc:
            return {"method": method, "bytes": entry.size, "error": str(exc),
                    "seconds": round(time.monotonic() - t0, 2)}  # fmt: skip
        return {
            "method": result.method,
            "bytes": entry.size,
            "seconds": round(result.seconds, 2),
            "mb_per_s": round(result.rate / 1e6, 4),
            "requests": result.requests,
            "error": None,
        }
    finally:
        await vehicle.close()


def compare(results: list[dict], outs: dict[str, Path], log_dir: Path | None) -> None:
    """Set ``identical`` on each result: its bytes against PX4's file of that size."""
    files = {f.stat().st_size: f for f in log_dir.glob("*/*.ulg")} if log_dir else {}
    for r in results:
        ref = files.get(r["bytes"])
        r["identical"] = (
            None
            if ref is None or r["error"]
            else outs[r["method"]].read_bytes() == ref.read_bytes()
        )


def run_address(address: str, methods: list[str], log_dir: Path | None, stall: float) -> list:
    with tempfile.TemporaryDirectory() as tmp:
        outs = {m: Path(tmp) / f"{m}.ulg" for m in methods}
        results = [asyncio.run(download(address, outs[m], m, stall)) for m in methods]
        compare(results, outs, log_dir)
    return results


def run_fresh(speed: float, log_s: float, methods: list[str], stall: float) -> dict:
    from px4 import Px4Sitl

    with tempfile.TemporaryDirectory() as tmp:
        sitl = Px4Sitl(Path(tmp) / "px4", speed=speed, rc_params="param set-default SDLOG_MODE 1\n")
        try:
            sitl.wait_estimator()
            time.sleep(log_s / speed)  # the logger writes in vehicle time
            stopped = sitl.module("logger", "stop")
            if stopped.returncode != 0:
                raise SystemExit(f"px4-logger stop failed: {stopped.stderr.strip()}")
            # Its last buffer reaches the file within a moment; wait until the size holds.
            sizes = []
            for _ in range(50):
                sizes.append(sum(f.stat().st_size for f in sitl.ulogs()))
                if len(sizes) > 2 and sizes[-1] == sizes[-3]:
                    break
                time.sleep(0.1)
            results = run_address(sitl.address, methods, sitl.workdir / "log", stall)
        finally:
            sitl.stop()
    return {"speed": speed, "results": results}


def summary(runs: list[dict]) -> dict:
    out: dict = {}
    for run in runs:
        for r in run["results"]:
            if r["error"] is None:
                out.setdefault(str(run["speed"]), {}).setdefault(r["method"], []).append(
                    r["mb_per_s"]
                )
    return {s: {m: round(statistics.median(v), 3) for m, v in ms.items()} for s, ms in out.items()}


def goals(runs: list[dict], summ: dict) -> dict:
    ftp = [v["ftp"] for v in summ.values() if "ftp" in v]
    identical = [r["identical"] for run in runs for r in run["results"] if r["error"] is None]
    worst = min(ftp) if ftp else None
    return {
        "ulog_download_mb_per_s": {
            "figure": worst,
            "limit": f">= {GOAL_MB_PER_S:g} (median over runs, slowest speed)",
            "met": worst is not None and worst >= GOAL_MB_PER_S,
        },
        "byte_identical": {
            "figure": f"{sum(1 for x in identical if x)} of {len(identical)}",
            "limit": "all",
            "met": bool(identical) and all(identical),
        },
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", metavar="ADDR", help="a running PX4 (default: start fresh SITLs)")
    p.add_argument("--log-dir", type=Path, help="with --connect: PX4's DIR/log, to compare bytes")
    p.add_argument("--methods", default="ftp,log")
    p.add_argument("--speed", default="1,10", help="PX4_SIM_SPEED_FACTOR values (default 1,10)")
    p.add_argument("--log-s", type=float, default=40.0, help="vehicle seconds logged (default 40)")
    p.add_argument("--repeats", type=int, default=3, help="runs per speed (default 3)")
    p.add_argument("--stall", type=float, default=10.0, help="seconds without data (default 10)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    methods = a.methods.split(",")
    if a.connect:
        runs = [{"speed": None, "results": run_address(a.connect, methods, a.log_dir, a.stall)}]
    else:
        speeds = [float(s) for s in a.speed.split(",")]
        runs = [run_fresh(s, a.log_s, methods, a.stall) for s in speeds for _ in range(a.repeats)]
    summ = summary(runs)
    out = {"runs": runs, "summary": summ, "goals": goals(runs, summ)}
    print(json.dumps(out, indent=None if a.json else 1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
