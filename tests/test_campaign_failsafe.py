"""A ground station killed mid-campaign: the vehicle lands by itself, resume sets it right.

Real processes throughout: a ``hexa-sitl``, ``hexagcs campaign run`` subprocesses (one
killed with SIGKILL in the middle of the campaign) and a pymavlink watcher that stays
silent as a ground station (its heartbeats are not a ground station's), so that nothing
but the vehicle's own failsafe can bring it down; for a while the ground station comes
back as a pilot's (heartbeats and hover sticks), holding the failsafe off.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

from conftest import M
from pymavlink import mavutil

from hexagcs.errors import EXIT_BUSY, EXIT_INCOMPLETE

SMOKE = Path(__file__).parent.parent / "missions" / "smoke.toml"
LOITER, LAND = 5, 9
SETTINGS = ("RC_OVERRIDE_TIME", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "DISARM_DELAY")
#: The campaign's other settings for the flight: its position hold (and its gain, which a
#: hover leaning into the air may raise) and the System ID parameters of its manoeuvres,
#: restored as well.
OTHERS = (
    "SID_POSHOLD",
    "SID_POS_SCALE",
    "SID_AXIS",
    "SID_SIGNAL",
    "SID_MAGNITUDE",
    "SID_F_START_HZ",
    "SID_F_STOP_HZ",
    "SID_T_REC",
    "SID_T_FADE_IN",
    "SID_T_FADE_OUT",
    "SID_NOISE",
    "SID_NOISE_HZ",
    "SID_DBL_T",
)
SPEEDUP = 20


def _campaign(port: int, mission: Path, out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "hexagcs.cli",
        "--connect",
        f"udpout:127.0.0.1:{port}",
        "campaign",
        "run",
        str(mission),
        "--out",
        str(out),
        "--quiet",
        *extra,
    ]


class Quiet:
    """Keeps the watcher's peer alive with heartbeats that are not a ground station's."""

    def __init__(self, client) -> None:
        self.c = client
        self.c.heartbeat_enabled = False
        self.last = 0.0

    def recv(self):
        now = time.monotonic()
        if now - self.last > 1.0:
            self.c.mav.heartbeat_send(
                M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
            self.last = now
        return self.c.recv(0.05)

    def heartbeat(self, timeout: float = 10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.recv()
            if m is not None and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                return m
        raise AssertionError("no vehicle heartbeat")


class StandIn(threading.Thread):
    """The vehicle's ground station (SYSID_MYGCS 255) back, as a pilot's: heartbeats and
    hover sticks 50 times a second."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=255, source_component=191
        )
        self.done = threading.Event()

    def run(self) -> None:
        mav = self.conn.mav
        while not self.done.wait(0.02):
            mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            mav.rc_channels_override_send(1, 1, 1500, 1500, 1500, 1500, *[65535] * 14)

    def stop(self) -> None:
        self.done.set()
        self.join(5)
        self.conn.close()


def _armed(hb) -> bool:
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def _params(client, names=SETTINGS) -> dict[str, float]:
    out = {}
    for name in names:
        m = client.param_get(name)
        assert m is not None, name
        out[name] = m.param_value
    return out


def test_killed_campaign_lands_on_the_failsafe_and_resume_restores(start_sitl, tmp_path):
    sitl = start_sitl(speedup=SPEEDUP)
    watcher = sitl.client(source_system=254)
    before = _params(watcher, SETTINGS + OTHERS)
    quiet = Quiet(watcher)
    # A longer gap than the shipped smoke mission's: the kill lands between the two
    # manoeuvres, after flight 1 has flown one but before it landed and noted its log.
    mission = tmp_path / "smoke.toml"
    mission.write_text(SMOKE.read_text().replace("gap_s = 0.5", "gap_s = 10"))
    out = tmp_path / "c"
    manifest = out / "manifest.json"
    proc = subprocess.Popen(
        _campaign(sitl.port, mission, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        end = time.monotonic() + 120
        while time.monotonic() < end and proc.poll() is None:
            quiet.recv()
            if manifest.exists() and "roll_chirp" in json.loads(manifest.read_text())["done"]:
                break
        assert proc.poll() is None, proc.communicate()
        # From the kill on another ground station holds the failsafe off, until the
        # resume below has seen the vehicle in the air.
        stand_in = StandIn(sitl.port)
        stand_in.start()
        proc.kill()
    finally:
        proc.wait(10)
    man = json.loads(manifest.read_text())
    assert man["done"] == ["roll_chirp"] and "log_id" not in man["flights"][0]
    # The values to put back were on disk before the runner changed anything.
    assert man["restore"], man
    assert {n: before[n] for n in man["restore"]} == man["restore"]
    assert {"RC_OVERRIDE_TIME", "FS_GCS_ENABLE"} <= set(man["restore"])
    hb = quiet.heartbeat()
    assert _armed(hb) and hb.custom_mode == LOITER
    flight = _params(watcher)
    assert flight["RC_OVERRIDE_TIME"] == -1 and flight["FS_GCS_ENABLE"] == 1

    # A resume while the vehicle is in the air leaves it alone and says so with its own
    # exit code.
    busy = subprocess.Popen(
        _campaign(sitl.port, mission, out, "--resume"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    end = time.monotonic() + 180  # a loaded host takes long to start a ground station
    while busy.poll() is None and time.monotonic() < end:
        quiet.recv()
    _, err = busy.communicate(timeout=10)
    assert busy.returncode == EXIT_BUSY, err
    assert "armed" in err and len(err.strip().splitlines()) == 1
    hb = quiet.heartbeat()
    assert _armed(hb) and hb.custom_mode == LOITER
    assert _params(watcher) == flight
    assert json.loads(manifest.read_text()) == man
    stand_in.stop()

    # No ground station at all: the failsafe lands and disarms the vehicle within its
    # timeout and a landing. hexa-sitl waits for FS_GCS_TIMEOUT of wall time too, which
    # at the SITL's speed is at most SPEEDUP times as much of its own.
    t0 = watcher.boot_ms
    limit_ms = (flight["FS_GCS_TIMEOUT"] * SPEEDUP + 30.0) * 1000.0
    modes = set()
    while True:
        hb = quiet.heartbeat()
        modes.add(hb.custom_mode)
        if not _armed(hb):
            break
        assert watcher.boot_ms - t0 < limit_ms, f"still armed in mode {hb.custom_mode}"
    assert LAND in modes

    # The resume puts the original values back, finds flight 1's log although the dead
    # run never noted its id, and flies the rest. A log download that fails ends the run
    # "incomplete" (exit 7), and the next --resume only downloads it.
    for attempt in range(2):
        done = subprocess.run(
            _campaign(sitl.port, mission, out, "--resume", "--json"),
            capture_output=True,
            text=True,
            timeout=300,
        )
        man = json.loads(manifest.read_text())
        assert man["restore"] == {} and _params(watcher, SETTINGS + OTHERS) == before
        assert man["flights"][0]["log"] == "flight1.bin"
        if done.returncode == 0 or "log download failed" not in man["reason"] or attempt:
            break
        assert done.returncode == EXIT_INCOMPLETE, done.stderr
    assert done.returncode == 0, (done.stderr, man["reason"])
    summary = json.loads(done.stdout)
    assert summary["status"] == "complete"
    assert sorted(summary["datasets"]) == ["roll_chirp", "roll_doublet"]
    assert [f["log"] for f in man["flights"]] == ["flight1.bin", "flight2.bin"]
