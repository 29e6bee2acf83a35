"""Two ground stations on one real ArduCopter SITL (``HEXAGCS_ARDUCOPTER``): a second link
(``--serial1``) carries another ground station's heartbeats, which ArduPilot routes to the
first; hexagcs on the first refuses to fly the vehicle, in one line with exit 8, before it
sends it anything.

ArduPilot passes a heartbeat on to every link except those it has already heard that
system and component on: the other ground station here is component 191 (hexagcs is 190;
another hexagcs, also 255/190, is not passed on, see docs/reliability.md)."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

from conftest import M, free_udp_port
from pymavlink import mavutil

MISSION = """
[mission]
name = "ac_hold_test"
path = "onboard"
rate_hz = 100
angle_limit_deg = 20
altitude_m = 3
settle_s = 1
gap_s = 0.5

[[manoeuvre]]
name = "roll_rate_chirp"
axis = "roll"
input = "rate"
signal = "chirp"
amplitude = 30
f_start_hz = 1.0
f_stop_hz = 8.0
duration_s = 6
use = "estimation"
"""


class OtherGcs(threading.Thread):
    """A ground station on the vehicle's second link: heartbeats once a second."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=255, source_component=191
        )
        self.done = threading.Event()
        self.heard = threading.Event()

    def run(self) -> None:
        last = 0.0
        while not self.done.is_set():
            if time.monotonic() - last > 1.0:
                self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                last = time.monotonic()
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                self.heard.set()

    def stop(self) -> None:
        self.done.set()
        self.join(5)
        self.conn.close()


def test_another_ground_station_on_a_second_link_is_refused(start_arducopter, tmp_path):
    port2 = free_udp_port()
    other = OtherGcs(port2)
    other.start()
    try:
        sitl = start_arducopter("--serial1", f"udpclient:127.0.0.1:{port2}")
        assert other.heard.wait(60), "no heartbeat from the vehicle on its second link"
        mission = tmp_path / "ac_hold_test.toml"
        mission.write_text(MISSION)
        cmd = [sys.executable, "-m", "hexagcs.cli", "--connect", sitl.address, "campaign"]
        cmd += ["run", str(mission), "--out", str(tmp_path / "c"), "--quiet"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    finally:
        other.stop()
    assert r.returncode == 8, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "another ground station drives the vehicle" in lines[0], lines
