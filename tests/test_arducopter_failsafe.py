"""A ground station killed during a SYSTEMID chirp on a real ArduCopter SITL
(``HEXAGCS_ARDUCOPTER``): the vehicle lands slowly on its GCS failsafe and disarms, and the
next run puts back every parameter the campaign set for its flight.

``hexagcs --connect ADDR campaign run`` runs as a subprocess and is killed with SIGKILL
while ArduCopter flies the chirp in SYSTEMID (a manual-throttle mode: without the
failsafe the campaign sets, ArduCopter continued "pilot control", its throttle fell to the
radio's and the vehicle hit the ground at 10 m/s). A pymavlink listener that never speaks
as a ground station watches what the vehicle does alone; the SITL's own output says how
fast it touched the ground ("SIM Hit ground at X m/s", a STATUSTEXT).
"""

from __future__ import annotations

import asyncio
import re
import subprocess
import sys
import threading
import time

from arducopter import MANUAL_THROTTLE_SPEEDUP
from conftest import M
from pymavlink import mavutil

from hexagcs.campaigns.mission import load_mission
from hexagcs.campaigns.runner import Options, run_campaign

MISSION = """
[mission]
name = "ac_failsafe_test"
path = "onboard"
rate_hz = 100
angle_limit_deg = 20
altitude_m = 4
settle_s = 1
gap_s = 0.5
position_hold = true

[mission.params]
LOG_BITMASK = 2

[[manoeuvre]]
name = "roll_rate_chirp"
axis = "roll"
input = "rate"
signal = "chirp"
amplitude = 30
f_start_hz = 1.0
f_stop_hz = 8.0
duration_s = 12
use = "estimation"
"""

LAND = 9
#: What the campaign sets for its flight (and the chirp's gate parameter).
SETTINGS = (
    "FS_GCS_ENABLE",
    "FS_OPTIONS",
    "FS_GCS_TIMEOUT",
    "RC_OVERRIDE_TIME",
    "DISARM_DELAY",
    "LOG_BITMASK",
    "SID_AXIS",
)
#: Fastest touchdown (m/s) that is a landing, not a fall: LAND's final descent is
#: LAND_SPEED (0.5 m/s by default).
TOUCHDOWN_MAX = 1.5


class Listener:
    """Receives what the vehicle sends to the ground station's port without ever sending
    a heartbeat (so nothing but the vehicle's own failsafe acts)."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=254, source_component=190
        )
        self.texts: list[str] = []

    def recv(self, timeout: float = 0.2):
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_type() == "STATUSTEXT":
            self.texts.append(m.text)
        return m

    def heartbeat(self, timeout: float = 10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.recv()
            if m is not None and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                return m
        raise AssertionError("no heartbeat from the vehicle")

    def params(self, names) -> dict[str, float]:
        out: dict[str, float] = {}
        for name in names:
            for _ in range(10):
                self.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
                end = time.monotonic() + 1.0
                while time.monotonic() < end and name not in out:
                    m = self.recv(0.1)
                    if m is not None and m.get_type() == "PARAM_VALUE" and m.param_id == name:
                        out[name] = m.param_value
                if name in out:
                    break
            assert name in out, f"no answer for {name}"
        return out

    def close(self) -> None:
        self.conn.close()


def _armed(hb) -> bool:
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def _touchdowns(texts: str) -> list[float]:
    return [abs(float(x)) for x in re.findall(r"Hit ground at (-?[0-9.]+) m/s", texts)]


def _tlog_texts(path) -> list[str]:
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match(type="STATUSTEXT")) is not None:
        out.append(m.text)
    log.close()
    return out


def _campaign(address: str, mission, out) -> list[str]:
    return [
        sys.executable,
        "-m",
        "hexagcs.cli",
        "--connect",
        address,
        "campaign",
        "run",
        str(mission),
        "--out",
        str(out),
    ]


def test_killed_during_a_chirp_lands_slowly_and_the_next_run_restores(start_arducopter, tmp_path):
    sitl = start_arducopter(speedup=MANUAL_THROTTLE_SPEEDUP)
    listener = Listener(sitl.port)
    listener.heartbeat(60)
    before = listener.params(SETTINGS)
    listener.close()
    assert before["FS_OPTIONS"] == 16  # ArduCopter's default: continue in pilot modes
    mission = tmp_path / "ac_failsafe_test.toml"
    mission.write_text(MISSION)
    out = tmp_path / "camp"
    proc = subprocess.Popen(
        _campaign(sitl.address, mission, out),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []

    def read() -> None:
        lines.extend(iter(proc.stderr.readline, ""))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        end = time.monotonic() + 240
        while time.monotonic() < end and proc.poll() is None:
            if any(x.startswith("roll_rate_chirp:") for x in lines):
                break
            time.sleep(0.05)
        assert proc.poll() is None, (proc.returncode, lines[-5:])
        time.sleep(0.3)  # a few vehicle seconds into the chirp
        proc.kill()
    finally:
        proc.wait(10)
    reader.join(5)
    # It said at the start what it set for the failsafe, and why.
    said = [x for x in lines if x.startswith("failsafe:")]
    assert said and "FS_GCS_ENABLE 5" in said[0] and "FS_OPTIONS 0" in said[0], lines[:5]

    listener = Listener(sitl.port)
    try:
        hb = listener.heartbeat()
        assert _armed(hb), "the vehicle was no longer flying when the ground station died"
        modes = set()
        end = time.monotonic() + 120
        while _armed(hb):
            assert time.monotonic() < end, f"still armed in mode {hb.custom_mode}"
            hb = listener.heartbeat()
            modes.add(hb.custom_mode)
        assert LAND in modes, (modes, listener.texts)
        assert not any("Continuing Pilot Control" in t for t in listener.texts), listener.texts
    finally:
        listener.close()
    touchdowns = _touchdowns("\n".join(listener.texts))
    assert touchdowns and max(touchdowns) < TOUCHDOWN_MAX, (touchdowns, listener.texts)

    # The next run (--resume) puts the original values back before it flies, flies the
    # chirp again and restores them after its own flight as well (its log is left on the
    # vehicle: downloading it would take longer than the rest of the test).
    opts = Options(address=sitl.address, resume=True, download_log=False)
    result = asyncio.run(run_campaign(load_mission(mission), out, opts))
    assert result.manifest["done"] == ["roll_rate_chirp"], result.manifest.get("reason")
    assert result.manifest["restore"] == {}
    listener = Listener(sitl.port)
    try:
        listener.heartbeat(30)
        assert listener.params(SETTINGS) == before
    finally:
        listener.close()
    # Its own flight landed as gently (the SITL's text is in the session's tlog).
    texts = _tlog_texts(out / "session2.tlog")
    assert _touchdowns("\n".join(texts)), texts
    assert max(_touchdowns("\n".join(texts))) < TOUCHDOWN_MAX, texts
