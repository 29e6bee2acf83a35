"""MAVProxy drives hexa-sitl: parameters, arming, RC override climb, log download."""

from __future__ import annotations

import json
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
MODULES = "param,ftp,log,rc,mode,arm,cmdlong,misc"


class MavProxy:
    """MAVProxy as a child process, fed commands on stdin, its output read by a thread."""

    def __init__(self, port: int, cwd: Path) -> None:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                MAVPROXY,
                f"--master=udpout:127.0.0.1:{port}",
                "--no-state",
                f"--default-modules={MODULES}",
            ],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def cmd(self, text: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout: float = 15.0) -> re.Match:
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(line)
            m = rx.search(line)
            if m:
                return m
        raise AssertionError(
            f"MAVProxy never printed {pattern!r}; output:\n" + "\n".join(self.seen[-40:])
        )

    def set_param(self, name: str, value: str, timeout: float = 20.0) -> None:
        """``param set`` until ``param show`` prints the value (MAVProxy may still be
        refreshing its parameter table right after connecting)."""
        end = time.monotonic() + timeout
        while True:
            self.cmd(f"param set {name} {value}")
            time.sleep(0.3)
            self.cmd(f"param show {name}")
            try:
                self.expect(rf"\b{name}\s+{re.escape(value)}", 1.5)
                return
            except AssertionError:
                if time.monotonic() > end:
                    raise

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


@pytest.mark.timeout(120)
def test_mavproxy_session(start_sitl, tmp_path) -> None:
    if not Path(MAVPROXY).exists():
        pytest.skip("MAVProxy not installed")
    s = start_sitl(speedup=5)
    mp = MavProxy(s.port, tmp_path)
    try:
        mp.expect(r"Detected vehicle 1:1", 30)
        n = int(mp.expect(r"Received (\d+) parameters", 30).group(1))
        from sitl.params import ParamStore

        assert n == len(ParamStore())

        # Parameters: set (MAVProxy retries until the echo matches), show, persisted.
        mp.set_param("DISARM_DELAY", "0")
        mp.set_param("ATC_RAT_RLL_P", "12.5")
        params = json.loads((s.state_dir / "params.json").read_text())
        assert params["ATC_RAT_RLL_P"] == 12.5 and params["DISARM_DELAY"] == 0

        # Arm in ALT_HOLD with the throttle stick centred, then climb on the stick.
        mp.cmd("mode ALT_HOLD")
        mp.expect(r"DO_SET_MODE: ACCEPTED|Mode ALT_HOLD")
        mp.cmd("rc 3 1500")
        time.sleep(0.3)
        mp.cmd("arm throttle")
        mp.expect(r"ARMED")
        mp.cmd("rc 3 1800")
        alt = 0.0
        end = time.monotonic() + 20
        while time.monotonic() < end and alt < 2.0:
            time.sleep(0.3)
            mp.cmd("status VFR_HUD")
            alt = float(mp.expect(r"VFR_HUD \{.*alt : ([-0-9.e]+)").group(1))
        assert alt >= 2.0, alt
        mp.cmd("rc 3 1500")
        mp.cmd("disarm force")
        mp.expect(r"DISARMED")

        # Logs: list and download, byte for byte.
        mp.cmd("log list")
        size = int(mp.expect(r"Log 1\s+numLogs 1 lastLog 1 size (\d+)").group(1))
        mp.cmd(f"log download 1 {tmp_path / 'dl.bin'}")
        mp.expect(r"Finished downloading", 40)
        log = (s.state_dir / "logs" / "00000001.BIN").read_bytes()
        assert len(log) == size
        assert (tmp_path / "dl.bin").read_bytes() == log
    finally:
        mp.close()
