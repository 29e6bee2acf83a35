"""Log download speed from hexa-sitl over UDP loopback, clean and through 10 % loss.

A log of ``--mb`` MB (default 24; seeded random bytes: the transfer does not look
inside) is put in a fresh state directory as ``logs/00000001.BIN`` before the vehicle
starts. Each method (``log``: LOG_REQUEST_DATA / LOG_DATA; ``ftp``: MAVLink FTP burst
reads, what ``auto`` picks) is timed at each loss (a relay dropping that fraction of the
frames in each direction), ``--repeat`` times; every download is checked byte for byte.

``--json`` prints ``{"bytes", "mb_per_s", "log_mb_per_s", "results": [{"method",
"loss", "mb_per_s", "runs"}]}`` with medians (MB = 10⁶ bytes); ``mb_per_s`` is the
default method at no loss, ``log_mb_per_s`` the log protocol at no loss.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from hexagcs.localsitl import LocalSitl
from hexagcs.vehicle import connect


def start_relay(port: int, loss: float, seed: int) -> tuple[subprocess.Popen, str]:
    relay = subprocess.Popen(
        [sys.executable, "-m", "hexagcs.link.relay", "--to", f"127.0.0.1:{port}"]
        + ["--loss", str(loss), "--seed", str(seed)],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = relay.stdout.readline() if relay.stdout else ""
    m = re.search(r"udp ([0-9.]+):(\d+)", line)
    if not m:
        relay.kill()
        raise RuntimeError(f"relay did not start: {line!r}")
    return relay, f"udpout:{m.group(1)}:{m.group(2)}"


async def download(address: str, out: Path, method: str) -> float:
    vehicle = await connect(address, timeout=10)
    try:
        entry = await vehicle.logs.entry(1)
        result = await vehicle.logs.download(1, out, method=method, resume=False, entry=entry)
        return result.rate / 1e6
    finally:
        await vehicle.close()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mb", type=float, default=24.0, help="log size in MB (default 24)")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--losses", default="0,0.1", help="comma-separated (default 0,0.1)")
    p.add_argument("--methods", default="ftp,log")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    size = int(a.mb * 1e6)
    results = []
    with tempfile.TemporaryDirectory(prefix="hexagcs-bench-") as tmp:
        state = Path(tmp) / "vehicle"
        (state / "logs").mkdir(parents=True)
        source = state / "logs" / "00000001.BIN"
        source.write_bytes(np.random.default_rng(1).bytes(size))
        (state / "logs" / "LASTLOG.TXT").write_text("1\n")
        reference = source.read_bytes()
        out = Path(tmp) / "log1.bin"
        with LocalSitl(speedup=1, state_dir=state) as sitl:
            for loss in (float(x) for x in a.losses.split(",")):
                for method in a.methods.split(","):
                    runs = []
                    for k in range(a.repeat):
                        relay = None
                        address = sitl.address
                        if loss > 0:
                            relay, address = start_relay(sitl.port, loss, seed=k)
                        try:
                            runs.append(asyncio.run(download(address, out, method)))
                        finally:
                            if relay is not None:
                                relay.terminate()
                                relay.wait(10)
                        if out.read_bytes() != reference:
                            raise SystemExit(f"{method} at loss {loss}: file differs")
                    results.append(
                        {
                            "method": method,
                            "loss": loss,
                            "mb_per_s": round(statistics.median(runs), 3),
                            "runs": [round(r, 3) for r in runs],
                        }
                    )
                    if not a.json:
                        print(f"{method:4s} loss {loss:.2f}: {results[-1]['mb_per_s']:.2f} MB/s")

    def pick(method: str) -> float | None:
        for r in results:
            if r["method"] == method and r["loss"] == 0:
                return r["mb_per_s"]
        return None

    summary = {
        "bytes": size,
        "mb_per_s": pick("ftp"),
        "log_mb_per_s": pick("log"),
        "results": results,
    }
    if a.json:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
