"""Failsafes of a real ``hexa-sitl`` process driven by pymavlink ground stations.

A link counts as lost after FS_GCS_TIMEOUT of both vehicle and wall time, so at a
speedup each loss takes FS_GCS_TIMEOUT wall seconds; the clients heartbeat often enough
(``heartbeat_period``) that the vehicle-time gaps stay short too.
"""

from __future__ import annotations

import pytest
from conftest import M

LAND, ALT_HOLD = 9, 2
SPEEDUP = 10


def _armed(hb) -> bool:
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def _vehicle_hb(c, cond, timeout=20.0):
    return c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and cond(m), timeout)


def _gcs(s, **kw):
    c = s.client(**kw)
    c.heartbeat_period = 0.02  # 0.2 s of vehicle time at SPEEDUP
    return c


def _count(c, fragment: str) -> int:
    return sum(fragment in t for t in c.texts)


@pytest.mark.timeout(120)
def test_gcs_failsafe_lands_twice_in_one_flight(start_sitl) -> None:
    s = start_sitl(speedup=SPEEDUP)
    gcs = _gcs(s)
    # Heartbeats of another system than SYSID_MYGCS (255) do not keep the link alive.
    stranger = _gcs(s, source_system=77)
    assert gcs.param_set("FS_GCS_ENABLE", 1).param_value == 1
    gcs.takeoff(climb_s=3.0)
    for loss in (1, 2):
        # The heartbeat stops; the RC override goes on (it is the heartbeat that is lost).
        gcs.heartbeat_enabled = False
        t0 = gcs.boot_ms
        hb = None
        while hb is None and gcs.boot_ms - t0 < 60_000:
            stranger.recv(0.0)  # keeps heartbeating
            hb = _vehicle_hb(gcs, lambda m: m.custom_mode == LAND, timeout=0.2)
        assert hb is not None, (loss, gcs.texts[-5:])
        assert _armed(hb) and hb.system_status == M.MAV_STATE_CRITICAL
        assert (gcs.boot_ms - t0) / 1000 >= 4.5  # FS_GCS_TIMEOUT, less a heartbeat period
        assert _count(gcs, "Failsafe: GCS lost, landing") == loss
        if loss == 2:
            break
        assert gcs.wait_sim(1.0)  # descending
        gcs.heartbeat_enabled = True
        assert gcs.wait_text("Failsafe: GCS back", timeout=10) is not None
        ack = gcs.set_mode(ALT_HOLD)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, gcs.texts[-3:]
        gcs.send_rc(1500, 1500, 1800, 1500)
        assert gcs.wait_sim(2.0)
        gcs.send_rc(1500, 1500, 1500, 1500)
        hb = _vehicle_hb(gcs, lambda m: True)
        assert _armed(hb) and hb.custom_mode == ALT_HOLD
        assert hb.system_status == M.MAV_STATE_ACTIVE
        assert gcs.wait("VFR_HUD").alt > 1.5
    hb = _vehicle_hb(gcs, lambda m: not _armed(m), timeout=30)
    assert hb is not None, gcs.texts[-5:]
    assert abs(gcs.wait("VFR_HUD").alt) < 0.3


@pytest.mark.timeout(120)
def test_endless_override_ends_when_its_ground_station_goes_silent(start_sitl) -> None:
    speedup = 4
    s = start_sitl(speedup=speedup)
    pilot = _gcs(s)
    # A second ground station, same system id, alive all along: its heartbeats must not
    # keep the dead one's override in force. It watches the vehicle land.
    watcher = _gcs(s)
    assert pilot.param_set("RC_OVERRIDE_TIME", -1).param_value == -1
    assert pilot.param_get("FS_GCS_ENABLE").param_value == 0
    pilot.takeoff(climb_s=3.0)
    alt0 = pilot.wait("VFR_HUD").alt
    assert alt0 > 1.5
    # The pilot's process dies: no heartbeat, no override, ever again.
    pilot.heartbeat_enabled = False
    pilot.rc = None
    t0 = pilot.boot_ms
    pilot.close()
    assert watcher.wait("HEARTBEAT", lambda m: watcher.boot_ms >= t0, 5) is not None
    assert watcher.wait_text("RC override dropped", timeout=20) is not None, watcher.texts[-5:]
    hb = _vehicle_hb(watcher, lambda m: m.custom_mode == LAND)
    assert hb is not None and _armed(hb)
    assert watcher.wait_text("Failsafe: radio lost", timeout=5) is not None
    hb = _vehicle_hb(watcher, lambda m: not _armed(m), timeout=30)
    assert hb is not None, watcher.texts[-5:]
    # Bounded in vehicle time: FS_GCS_TIMEOUT of wall time (at most that times the
    # speedup of vehicle time), the descent at LAND_SPEED (0.5 m/s), 1 s on the ground,
    # and a few seconds to spare.
    took = (watcher.boot_ms - t0) / 1000
    assert took < 5.0 * speedup + alt0 / 0.5 + 1.0 + 6.0, (took, alt0)
    assert abs(watcher.wait("VFR_HUD").alt) < 0.3


@pytest.mark.timeout(90)
def test_rc_override_only_from_the_vehicles_ground_station(start_sitl) -> None:
    s = start_sitl(speedup=SPEEDUP)
    gcs = _gcs(s)
    stranger = _gcs(s, source_system=77)

    def channel1(c) -> int:
        return c.wait("RC_CHANNELS").chan1_raw

    def rejected(c) -> int:
        return c.wait("SYS_STATUS").errors_comm

    before = rejected(gcs)
    for _ in range(5):
        stranger.send_rc(1700, 1500, 1000, 1500)
        stranger.wait_sim(0.2)
    stranger.rc = None
    assert gcs.wait_sim(0.5)
    assert channel1(gcs) == 0
    assert rejected(gcs) - before >= 5
    # The same stranger is obeyed once it is the configured ground station.
    assert gcs.param_set("SYSID_MYGCS", 77).param_value == 77
    stranger.send_rc(1700, 1500, 1000, 1500)
    assert stranger.wait("RC_CHANNELS", lambda m: m.chan1_raw == 1700, 5) is not None
    gcs.send_rc(1300, 1500, 1000, 1500)
    assert gcs.wait_sim(0.5)
    assert channel1(gcs) == 1700
