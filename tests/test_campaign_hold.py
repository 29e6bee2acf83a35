"""One ground station at a time, against a real hexa-sitl.

A hexagcs that holds the vehicle (its link and heartbeat kept up, as an autotune does while
it identifies on the ground) makes another hexagcs refuse to fly it in one line, exit 8,
before it changes anything; a ground station that sends RC overrides or changes the mode
during a campaign stops it before its next manoeuvre; a vehicle flown or retuned since a
campaign is noticed before gains go up.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import M

from hexagcs.campaigns.hold import changed_since, holding
from hexagcs.campaigns.mission import load_mission
from hexagcs.campaigns.runner import CampaignAborted, Options, run_campaign
from hexagcs.errors import EXIT_BUSY
from hexagcs.vehicle import connect

SMOKE = Path(__file__).parent.parent / "missions" / "smoke.toml"
SETTINGS = ("RC_OVERRIDE_TIME", "FS_GCS_ENABLE", "DISARM_DELAY", "SID_AXIS", "SID_POSHOLD")
ALT_HOLD = 2


def _address(sitl) -> str:
    return f"udpout:127.0.0.1:{sitl.port}"


def _listener(sitl, timeout: float = 60.0):
    """A client that hears the vehicle without being a ground station (its heartbeats,
    which the vehicle passes on to the other peers, are an onboard computer's)."""
    c = sitl.client(connect=False, source_system=254)
    c.heartbeat_enabled = False
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        c.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        if c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1, 0.5) is not None:
            return c
    raise AssertionError(f"no heartbeat from hexa-sitl; stderr:\n{sitl.stderr()}")


def _params(client) -> dict[str, float]:
    return {n: client.param_get(n).param_value for n in SETTINGS}


def test_a_held_vehicle_is_refused_in_one_line_before_anything_changes(start_sitl, tmp_path):
    sitl = start_sitl(speedup=20)
    watcher = _listener(sitl)
    before = _params(watcher)
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "hexagcs.cli", "--connect", _address(sitl), "campaign", "run"]
    cmd += [str(SMOKE), "--out", str(out), "--quiet"]

    async def second_while_held() -> subprocess.CompletedProcess:
        async with holding(_address(sitl)):
            return await asyncio.to_thread(
                subprocess.run, cmd, capture_output=True, text=True, timeout=120
            )

    r = asyncio.run(second_while_held())
    assert r.returncode == EXIT_BUSY, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "another ground station drives the vehicle" in lines[0], lines
    assert "heartbeats of a ground station" in lines[0]
    # Nothing was sent: never armed, no parameter changed, nothing left to restore.
    hb = watcher.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1, 5)
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert _params(watcher) == before
    assert not (out / "manifest.json").exists()  # nothing started, nothing to resume
    # Once the holder is gone the same command flies.
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr


class Intruder(threading.Thread):
    """Another ground station's stick stream or mode command, from the moment the campaign
    has flown its first manoeuvre (no heartbeats: only what it does gives it away).

    Its sticks go out at 50 Hz of vehicle time, as the campaign's own do: the same stream
    at 50 Hz of wall time would be one override in twenty of the vehicle's at speedup 20,
    a stream no real ground station sends.
    """

    def __init__(self, sitl, manifest: Path, what: str, speedup: float) -> None:
        super().__init__(daemon=True)
        self.client = sitl.client(connect=False, source_system=255, source_component=191)
        self.client.heartbeat_enabled = False
        self.manifest = manifest
        self.what = what
        self.period = 0.02 / speedup
        self.done = threading.Event()
        self.acted = False

    def _first_flown(self) -> bool:
        try:
            return "roll_chirp" in json.loads(self.manifest.read_text())["done"]
        except (OSError, ValueError, KeyError):
            return False

    def run(self) -> None:
        while not self.done.is_set() and not self._first_flown():
            time.sleep(0.02)
        if self.done.is_set():
            return
        if self.what == "mode":
            self.ack = self.client.set_mode(ALT_HOLD)
            self.acted = True
            return
        while not self.done.wait(self.period):
            self.client.mav.rc_channels_override_send(1, 1, 1500, 1500, 1580, 1500, *[65535] * 14)
            self.acted = True

    def stop(self) -> None:
        self.done.set()
        self.join(5)


@pytest.mark.parametrize(
    ("what", "said"),
    [("rc", "RC channel 3 at 1580 µs"), ("mode", "mode ALT_HOLD, commanded LOITER")],
)
def test_another_ground_station_driving_stops_the_campaign_before_its_next_manoeuvre(
    start_sitl, tmp_path, what, said
):
    sitl = start_sitl(speedup=20)
    _listener(sitl).close()  # started and answering
    # A longer gap than the shipped mission's: the intruder acts in it.
    src = tmp_path / "smoke.toml"
    src.write_text(SMOKE.read_text().replace("gap_s = 0.5", "gap_s = 10"))
    mission = load_mission(src)
    out = tmp_path / "c"
    intruder = Intruder(sitl, out / "manifest.json", what, speedup=20)
    intruder.start()
    try:
        with pytest.raises(CampaignAborted) as err:
            asyncio.run(run_campaign(mission, out, Options(address=_address(sitl))))
    finally:
        intruder.stop()
    assert intruder.acted
    msg = str(err.value)
    assert "before roll_doublet: another ground station drives the vehicle" in msg, msg
    assert said in msg and "\n" not in msg
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "aborted" and man["done"] == ["roll_chirp"]
    assert man["restore"] == {}  # landed, disarmed, settings back


def test_a_vehicle_flown_or_retuned_since_the_campaign_is_noticed(start_sitl, tmp_path):
    sitl = start_sitl(speedup=20)
    _listener(sitl).close()
    out = tmp_path / "c"
    result = asyncio.run(run_campaign(load_mission(SMOKE), out, Options(address=_address(sitl))))
    man = result.manifest
    gains = {n: man["parameters"][n] for n in ("ATC_RAT_RLL_P", "ATC_RAT_RLL_D")}

    async def check() -> str | None:
        v = await connect(_address(sitl), timeout=15.0)
        try:
            return await changed_since(v, man, gains)
        finally:
            await v.close()

    assert asyncio.run(check()) is None
    # Another ground station retunes it ...
    other = sitl.client()
    other.param_set("ATC_RAT_RLL_P", gains["ATC_RAT_RLL_P"] * 2)
    assert "ATC_RAT_RLL_P is" in asyncio.run(check())
    other.param_set("ATC_RAT_RLL_P", gains["ATC_RAT_RLL_P"])
    # ... or flies it (a new log).
    other.takeoff(climb_s=1.0)
    assert other.set_mode(9).result == M.MAV_RESULT_ACCEPTED  # LAND
    assert other.wait("HEARTBEAT", lambda m: not m.base_mode & 128 and m.get_srcSystem() == 1, 60)
    other.close()
    why = asyncio.run(check())
    assert why is not None and "flew since the campaign" in why, why
