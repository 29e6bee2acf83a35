"""Speed of hexa-sitl: real-time factor, reliable speedup for RC overrides, log download.

``python benchmarks/sitl_speed.py --json`` prints:

- ``rtf``: simulated seconds per wall second of a disarmed vehicle at ``--speedup max``
  streaming its default telemetry to one connected client (median over repeats);
- ``max_reliable_speedup``: the largest ``--speedup`` tried at which RC overrides sent at
  50 Hz of vehicle time (the client watches ``time_boot_ms``) are all applied in order,
  as reported back in RC_CHANNELS at the control rate (median over repeats);
- ``log_download_MBps``: LOG_DATA throughput of a whole log to a pymavlink client.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402

SPEEDUPS = (5, 10, 20, 30, 50, 75, 100, 150, 200, 300)


class Sitl:
    """A hexa-sitl process and a raw UDP client socket talking to it."""

    def __init__(self, speedup: str, state: Path) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "sitl",
                "--listen",
                f"127.0.0.1:{self.port}",
                "--state-dir",
                str(state),
                "--speedup",
                speedup,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.connect(("127.0.0.1", self.port))
        self.sock.settimeout(0.2)
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True

    def send(self, msg) -> None:
        self.sock.send(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def heartbeat(self) -> None:
        self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def recv(self) -> list:
        try:
            data = self.sock.recv(65535)
        except (TimeoutError, ConnectionRefusedError):
            return []
        return [m for m in (self.mav.parse_buffer(data) or []) if m.get_msgId() >= 0]

    def connect(self, timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.heartbeat()
            if any(m.get_type() == "HEARTBEAT" for m in self.recv()):
                return
        raise RuntimeError("hexa-sitl did not answer")

    def command(self, cmd: int, *p: float) -> None:
        p = list(p) + [0.0] * (7 - len(p))
        self.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))

    def close(self) -> None:
        self.sock.close()
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def measure_rtf(seconds: float) -> float:
    with tempfile.TemporaryDirectory() as d:
        s = Sitl("max", Path(d))
        try:
            s.connect()
            first = None
            t0 = time.monotonic()
            last_hb = t0
            while True:
                now = time.monotonic()
                if now - last_hb > 0.5:
                    s.heartbeat()
                    last_hb = now
                for m in s.recv():
                    t = getattr(m, "time_boot_ms", None)
                    if t is None:
                        continue
                    if first is None:
                        first = (t, now)
                        t0 = now
                    last = (t, now)
                if first is not None and now - t0 >= seconds:
                    break
            return (last[0] - first[0]) / 1000.0 / (last[1] - first[1])
        finally:
            s.close()


def overrides_reliable(speedup: int, n: int = 100) -> bool:
    """Send ``n`` distinct channel-5 overrides at 50 Hz of sim time; all applied in order?"""
    with tempfile.TemporaryDirectory() as d:
        s = Sitl(str(speedup), Path(d))
        try:
            s.connect()
            # Only RC_CHANNELS, every control period (capped at SCHED_LOOP_HZ by the
            # vehicle): the client's own decoding time is then the smallest it can be.
            s.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 0, 0))
            s.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_RC_CHANNELS, 1000)
            sent: list[int] = []
            seen: list[int] = []
            next_ms = None
            end = time.monotonic() + max(10.0, 4.0 * n * 0.02 / speedup + 5.0)
            while time.monotonic() < end:
                for m in s.recv():
                    if m.get_type() != "RC_CHANNELS":
                        continue
                    if m.chan5_raw and (not seen or seen[-1] != m.chan5_raw):
                        seen.append(m.chan5_raw)
                    if next_ms is None:
                        next_ms = m.time_boot_ms + 100
                    if len(sent) < n and m.time_boot_ms >= next_ms:
                        value = 1100 + len(sent)
                        chans = [65535] * 4 + [value] + [65535] * 13
                        s.send(M.MAVLink_rc_channels_override_message(1, 1, *chans))
                        sent.append(value)
                        next_ms += 20
                if len(sent) == n and seen and seen[-1] == sent[-1]:
                    break
            return seen == sent
        finally:
            s.close()


def max_reliable_speedup() -> int:
    best = 0
    for sp in SPEEDUPS:
        if not overrides_reliable(sp):
            break
        best = sp
    return best


def log_download_rate() -> float:
    """MB/s of a LOG_REQUEST_DATA transfer of a ~2 MB log to this client."""
    with tempfile.TemporaryDirectory() as d:
        logs = Path(d) / "logs"
        logs.mkdir()
        # A synthetic log file: the transfer does not care what the bytes are.
        (logs / "00000001.BIN").write_bytes(os.urandom(2_000_000))
        (logs / "LASTLOG.TXT").write_text("1\r\n")
        s = Sitl("1", Path(d))
        try:
            s.connect()
            size = 2_000_000
            got: dict[int, int] = {}
            s.send(M.MAVLink_log_request_data_message(1, 1, 1, 0, 0xFFFFFFFF))
            t0 = time.monotonic()
            t_last = t0
            while time.monotonic() - t_last < 1.0:
                for m in s.recv():
                    if m.get_type() == "LOG_DATA":
                        got[m.ofs] = m.count
                        t_last = time.monotonic()
                if sum(got.values()) >= size:
                    break
            return sum(got.values()) / (t_last - t0) / 1e6
        finally:
            s.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=5.0, help="wall seconds per rtf run")
    args = ap.parse_args()
    rtfs = [measure_rtf(args.seconds) for _ in range(args.repeats)]
    speeds = [max_reliable_speedup() for _ in range(args.repeats)]
    rates = [log_download_rate() for _ in range(args.repeats)]
    out = {
        "rtf": round(statistics.median(rtfs), 1),
        "rtf_runs": [round(r, 1) for r in rtfs],
        "max_reliable_speedup": statistics.median(speeds),
        "max_reliable_speedup_runs": speeds,
        "speedups_tried": list(SPEEDUPS),
        "log_download_MBps": round(statistics.median(rates), 2),
        "log_download_MBps_runs": [round(r, 2) for r in rates],
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:28s} {v}")


if __name__ == "__main__":
    main()
