"""Reading real flight logs, against pymavlink's DFReader and pyulog in the same run.

* DataFlash: a log of at least ``--mb`` MB (default 100) is built in a temporary directory
  from a real ArduCopter log: its header records (FMT, FMTU, UNIT, MULT, PARM, …) once,
  then its data records over and over, each copy's TimeUS shifted past the previous one.
  Both readers read the messages identification needs (``signals.DATAFLASH_TYPES`` and
  the always-read PARM/MODE/MSG/VER/ARM/EV): hexagcs's ``dataflash.read`` and DFReader's
  type-filtered scan (``recv_match(type=...)`` until the end).
* ULog: hexagcs's ``ulog.load`` of the topics identification needs, and pyulog's ``ULog``
  with the same topic filter, on a PX4 log.
* ``hexagcs ident`` on the real ArduCopter log, report included (a subprocess, as a user
  runs it).

``--json`` prints ``{"dataflash_mb_per_s", "dfreader_mb_per_s", "dataflash_speedup",
"ulog_mb_per_s", "pyulog_mb_per_s", "ident_s", "dataflash_mb", "runs": {...}}``: medians of
``--repeat`` runs after one untimed warm-up of each ULog reader (DFReader once unless
``--repeat-dfreader``), MB = 10⁶ bytes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hexagcs.logfiles import dataflash, ulog
from hexagcs.logfiles.signals import DATAFLASH_TYPES, ULOG_TOPICS

DATA = Path(__file__).resolve().parent.parent / "tests" / "data"


def build_big_log(src: Path, dst: Path, min_bytes: int) -> int:
    """Header of ``src`` once, then its data records repeated with TimeUS shifted; size."""
    buf = np.fromfile(src, dtype=np.uint8)
    offsets, _, _, _ = dataflash.record_offsets(buf)
    log = dataflash.read(src, types=())
    by_id = {f.type_id: f for f in log.formats.values()}
    ids = buf[offsets + 2]
    lengths = np.array([by_id[i].length if i in by_id else 0 for i in range(256)])[ids]
    header_ids = [log.formats[n].type_id for n in dataflash.HEADER_TYPES if n in log.formats]
    is_header = np.isin(ids, header_ids)
    header = buf[dataflash._spans(offsets[is_header], lengths[is_header])]
    data_off, data_len = offsets[~is_header], lengths[~is_header]
    body = buf[dataflash._spans(data_off, data_len)]
    # where each data record's TimeUS sits inside ``body``
    starts = np.concatenate([[0], np.cumsum(data_len)[:-1]])
    timed = np.array([by_id[i].columns[:1] == ("TimeUS",) for i in ids[~is_header]])
    t_pos = starts[timed] + 3
    t_idx = t_pos[:, None] + np.arange(8)[None, :]
    times = body[t_idx].copy().view("<u8").reshape(-1)
    span = int(times.max() - times.min()) + 1000
    copies = max(1, -(-(min_bytes - header.size) // body.size))
    with dst.open("wb") as fh:
        fh.write(header.tobytes())
        for k in range(copies):
            shifted = body.copy()
            shifted[t_idx] = (times + k * span).view(np.uint8).reshape(-1, 8)
            fh.write(shifted.tobytes())
    return dst.stat().st_size


def time_dataflash(path: Path) -> float:
    t = time.perf_counter()
    dataflash.read(path, DATAFLASH_TYPES)
    return time.perf_counter() - t


def time_dfreader(path: Path) -> tuple[float, int]:
    from pymavlink import DFReader

    t = time.perf_counter()
    r = DFReader.DFReader_binary(str(path))
    wanted = list(DATAFLASH_TYPES) + list(dataflash.ALWAYS)
    n = 0
    while r.recv_match(type=wanted) is not None:
        n += 1
    return time.perf_counter() - t, n


def time_ulog(path: Path) -> float:
    t = time.perf_counter()
    ulog.load(path, ULOG_TOPICS)
    return time.perf_counter() - t


def time_pyulog(path: Path) -> float:
    from pyulog import ULog

    t = time.perf_counter()
    ULog(str(path), sorted(set(ULOG_TOPICS) | set(ulog.ALWAYS)), disable_str_exceptions=True)
    return time.perf_counter() - t


def time_ident(path: Path, out: Path) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "hexagcs.cli", "ident", str(path), "--out", str(out)],
                   check=True, capture_output=True, text=True)  # fmt: skip
    elapsed = time.perf_counter() - t
    if not (out / "report.md").exists():
        raise RuntimeError("hexagcs ident wrote no report")
    return elapsed


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mb", type=float, default=100.0, help="DataFlash log size (default 100 MB)")
    p.add_argument("--log", type=Path, default=DATA / "arducopter_4.3.7_quad_auto.bin",
                   help="the real ArduCopter log to build it from and to identify")  # fmt: skip
    p.add_argument("--ulog", type=Path, default=DATA / "px4_sitl_events.ulg")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--repeat-dfreader", type=int, default=1)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        big = Path(tmp) / "big.bin"
        size = build_big_log(args.log, big, int(args.mb * 1e6))
        time_ulog(args.ulog), time_pyulog(args.ulog)  # imports and page cache, not timed
        ours = [time_dataflash(big) for _ in range(args.repeat)]
        peer = [time_dfreader(big) for _ in range(args.repeat_dfreader)]
        counts = dataflash.read(big, DATAFLASH_TYPES).messages
        n_ours = sum(len(c["TimeUS"]) for c in counts.values())
        if peer[0][1] != n_ours:
            raise RuntimeError(f"DFReader read {peer[0][1]} records, hexagcs {n_ours}")
        big.unlink()
        u_size = args.ulog.stat().st_size
        u_ours = [time_ulog(args.ulog) for _ in range(args.repeat)]
        u_peer = [time_pyulog(args.ulog) for _ in range(args.repeat)]
        ident = [time_ident(args.log, Path(tmp) / f"report{i}") for i in range(args.repeat)]
    med = statistics.median
    out = {
        "dataflash_mb_per_s": round(size / 1e6 / med(ours), 2),
        "dfreader_mb_per_s": round(size / 1e6 / med(t for t, _ in peer), 2),
        "dataflash_speedup": round(med(t for t, _ in peer) / med(ours), 1),
        "ulog_mb_per_s": round(u_size / 1e6 / med(u_ours), 2),
        "pyulog_mb_per_s": round(u_size / 1e6 / med(u_peer), 2),
        "ident_s": round(med(ident), 2),
        "dataflash_mb": round(size / 1e6, 1),
        "records_read": n_ours,
        "runs": {"dataflash_s": [round(x, 3) for x in ours],
                 "dfreader_s": [round(t, 3) for t, _ in peer],
                 "ulog_s": [round(x, 4) for x in u_ours], "pyulog_s": [round(x, 4) for x in u_peer],
                 "ident_s": [round(x, 2) for x in ident]},
    }  # fmt: skip
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
