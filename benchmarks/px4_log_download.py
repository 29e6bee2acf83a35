"""ULog download speed from a running PX4 (its SITL or a real vehicle), per method.

The largest log the vehicle lists is downloaded with each method (``ftp``: MAVFTP burst
reads from ``/log/<date>/<time>.ulg``, what ``auto`` picks for PX4; ``log``:
LOG_REQUEST_DATA / LOG_DATA), from scratch. With ``--log-dir`` (PX4's ``DIR/log`` of its
SITL) each download is compared byte for byte with the file of the same size there.

``--json`` prints ``{"bytes", "mb_per_s", "results": [{"method", "mb_per_s", "seconds",
"identical", "error"}]}`` (MB = 10⁶ bytes); ``mb_per_s`` is the default method's.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
import time
from pathlib import Path

from hexagcs.errors import HexaError
from hexagcs.vehicle import connect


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
            "error": None,
        }
    finally:
        await vehicle.close()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True, metavar="ADDR")
    p.add_argument("--log-dir", type=Path, help="PX4's DIR/log, to compare the bytes")
    p.add_argument("--methods", default="ftp,log")
    p.add_argument("--stall", type=float, default=10.0, help="seconds without data (default 10)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    files = {f.stat().st_size: f for f in a.log_dir.glob("*/*.ulg")} if a.log_dir else {}
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for method in a.methods.split(","):
            out = Path(tmp) / f"{method}.ulg"
            r = asyncio.run(download(a.connect, out, method, a.stall))
            ref = files.get(r["bytes"])
            r["identical"] = (
                None if ref is None or r["error"] else out.read_bytes() == ref.read_bytes()
            )
            results.append(r)
    first = results[0]
    summary = {"bytes": first["bytes"], "mb_per_s": first.get("mb_per_s"), "results": results}
    print(json.dumps(summary, indent=None if a.json else 1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
