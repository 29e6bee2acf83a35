"""The discrete AC_PID model against the real ArduCopter SITL (``HEXAGCS_ARDUCOPTER``).

ArduCopter flies a roll-rate step and its reversal in ACRO with its default gains and
logs RATE and PIDR at the loop rate; the model, fed the logged target and measured rate,
must give the rate controller's logged output (RATE.ROut) sample by sample.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink import mavutil

from hexagcs.autopilots.arducopter import controller as ardupilot
from hexagcs.logfiles import dataflash

M = mavutil.mavlink
ACRO, STABILIZE = 1, 0
LOG_ATTITUDE_FAST, LOG_PID = 1 << 0, 1 << 12  # LOG_BITMASK bits: RATE and PIDR at loop rate
FORCE = 21196  # MAV_CMD_COMPONENT_ARM_DISARM's magic number: skip the checks


class Link:
    """A minimal pymavlink ground station: heartbeats, RC override kept alive, sim time."""

    def __init__(self, address: str) -> None:
        self.c = mavutil.mavlink_connection(address, source_system=255, source_component=190)
        self.boot_ms = 0
        self.rc: list[int] | None = None
        self._rc_ms = -(10**9)
        self._hb = 0.0
        self.texts: list[str] = []

    def pump(self, timeout: float = 0.05):
        now = time.monotonic()
        if now - self._hb > 0.5:
            self.c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._hb = now
        if self.rc is not None and self.boot_ms - self._rc_ms >= 100:
            self.c.mav.rc_channels_override_send(1, 1, *self.rc)
            self._rc_ms = self.boot_ms
        m = self.c.recv_match(blocking=True, timeout=timeout)
        if m is not None:
            self.boot_ms = max(self.boot_ms, getattr(m, "time_boot_ms", 0) or 0)
            if m.get_type() == "STATUSTEXT":
                self.texts.append(m.text)
        return m

    def sticks(self, roll: int, pitch: int, throttle: int, yaw: int) -> None:
        self.rc = [roll, pitch, throttle, yaw] + [65535] * 14  # 5–8: the mode switch stays
        self._rc_ms = -(10**9)

    def fly(self, seconds: float, timeout: float = 60.0) -> None:
        start, end = self.boot_ms, time.monotonic() + timeout
        while self.boot_ms - start < seconds * 1000:
            assert time.monotonic() < end, f"simulation stalled; texts: {self.texts[-5:]}"
            self.pump()

    def until(self, cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond(self.pump()):
                return True
        return False

    def until_vehicle(self, cond, vehicle_s: float, wall_s: float = 600.0) -> bool:
        """``until`` in the vehicle's time: a loaded machine slows the SITL, not the test."""
        start, end = None, time.monotonic() + wall_s
        while time.monotonic() < end:
            if cond(self.pump()):
                return True
            start = start or self.boot_ms  # the first report of the vehicle's time
            if start and self.boot_ms - start >= vehicle_s * 1000:
                return False
        return False

    def param_set(self, name: str, value: float) -> float | None:
        self.c.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
        m = []
        ok = self.until(
            lambda x: (
                x is not None
                and x.get_type() == "PARAM_VALUE"
                and x.param_id == name
                and not m.append(x)
            ),
            10,
        )
        return m[-1].param_value if ok else None

    def arm(self, value: int, force: bool) -> None:
        self.c.mav.command_long_send(
            1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, value, FORCE if force else 0, 0, 0, 0, 0, 0
        )


def _rate_step_flight(sitl) -> None:
    link = Link(sitl.address)
    assert link.until(lambda m: m is not None and m.get_type() == "HEARTBEAT", 30)
    link.c.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 20, 1)
    bitmask = link.param_set("LOG_BITMASK", 180222 | LOG_ATTITUDE_FAST | LOG_PID)
    assert bitmask is not None and int(bitmask) & LOG_PID
    link.sticks(1500, 1500, 1000, 1500)
    # The attitude estimate is what ACRO needs; the slow pre-arm checks (gyro and accel
    # consistency of the simulated IMUs) are skipped by arming with force.
    assert link.until_vehicle(lambda m: any("EKF3 active" in t for t in link.texts), 60), link.texts
    # The flight itself at 2x: at 10x on a loaded machine the SITL's log writer fell behind
    # and dropped records in stretches, and the replay needs runs without a gap.
    assert link.param_set("SIM_SPEEDUP", 2) == 2
    armed = False
    for _ in range(20):  # a command can be lost, or come before the vehicle is ready
        link.arm(1, force=True)
        armed = link.until(
            lambda m: (
                m is not None
                and m.get_type() == "HEARTBEAT"
                and m.get_srcSystem() == 1
                and m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            ),
            2,
        )
        if armed:
            break
    assert armed, link.texts
    link.sticks(1500, 1500, 1700, 1500)  # climb in STABILIZE
    link.fly(2.5)
    link.sticks(1500, 1500, 1450, 1500)
    link.fly(1.0)
    link.c.set_mode(ACRO)
    link.fly(1.0)
    link.sticks(1650, 1500, 1450, 1500)  # roll-rate step
    link.fly(0.6)
    link.sticks(1350, 1500, 1450, 1500)  # and its reversal
    link.fly(0.6)
    link.sticks(1500, 1500, 1450, 1500)
    link.fly(0.8)
    link.arm(0, force=True)  # the log of the flight closes on disarm
    link.fly(1.5)
    link.c.close()


def test_acpid_model_matches_the_flown_roll_rate_controller(start_arducopter):
    sitl = start_arducopter(speedup=10)  # to the EKF's start; the flight at 2x (below)
    _rate_step_flight(sitl)
    logs = sorted(sitl.logs_dir.glob("*.BIN"))
    assert logs, sitl.output()
    log = dataflash.read(logs[-1], ["RATE", "PIDR", "MODE", "ARM"])
    rate, pidr, mode = (log.messages[k] for k in ("RATE", "PIDR", "MODE"))
    t_acro = mode["TimeUS"][list(mode["Mode"]).index(ACRO)]
    # the disarm; some logs of this build hold no ARM record (the EV events only), and the
    # log ends at the disarm anyway
    arm = log.messages.get("ARM")
    t_disarm = arm["TimeUS"][-1] if arm is not None else rate["TimeUS"][-1] + 1
    # Each rate-controller run writes a RATE and a PIDR record with the same TimeUS; pair
    # them by time (a record of either can be missing where the log's buffer was full or
    # where the log ends), and judge the runs both hold.
    win = np.flatnonzero((rate["TimeUS"] >= t_acro) & (rate["TimeUS"] < t_disarm))
    _, hit_r, sel_p = np.intersect1d(rate["TimeUS"][win], pidr["TimeUS"], return_indices=True)
    sel = win[hit_r]
    assert sel.size >= 0.95 * win.size  # nearly every run has both records
    gains = ardupilot.gains_from_params(log.params, "roll")
    assert (gains.fltt_hz, gains.flte_hz, gains.fltd_hz) == (20.0, 0.0, 20.0)
    assert abs(gains.p - 0.135) < 1e-6 and abs(gains.d - 0.0036) < 1e-6
    assert ardupilot.unmodelled(log.params, "roll") == []
    # The replay is exact between dropped records (the SITL's log drops some every few
    # dozen runs): judge it on every stretch without a gap, each started from the state
    # PIDR logged where it starts (the filters' memory is a few runs at 20 Hz and 400 Hz).
    gaps = np.flatnonzero(np.diff(rate["TimeUS"][sel]) > 4000) + 1
    bounds = np.concatenate(([0], gaps, [sel.size]))
    judged, rdes_judged, worst = 0, [], 0.0
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        if hi - lo < 10:
            continue
        runs, runs_p = sel[lo:hi], sel_p[lo:hi]
        rdes = np.radians(rate["RDes"][runs].astype(float))
        p0 = runs_p[0]
        initial = (pidr["Tar"][p0], pidr["Err"][p0], pidr["D"][p0] / gains.d, pidr["I"][p0])
        out = ardupilot.replay_rate_log(
            gains,
            rate["TimeUS"][runs] * 1e-6,
            rdes,
            np.radians(rate["R"][runs].astype(float)),
            limit=pidr["Flags"][runs_p] & 1,
            initial=initial,
        )
        logged = rate["ROut"][runs][1:].astype(float)
        worst = max(worst, float(np.max(np.abs(out - logged))))
        judged += hi - lo
        rdes_judged.append(rdes)
    assert np.median(np.diff(rate["TimeUS"][sel].astype(np.int64))) == 2499  # 400 Hz
    if judged < 400:  # less than a second of runs in stretches without a dropped record
        pytest.skip(
            f"this flight's log dropped too many records ({judged} runs in stretches without "
            "a gap): the exact replay is judged on tests/data/arducopter_sitl_acro_rollstep.bin"
        )
    rdes_all = np.concatenate(rdes_judged)  # the step and its reversal among them
    assert np.max(rdes_all) > math.radians(50) and np.min(rdes_all) < -math.radians(50)
    scale = np.max(np.abs(rate["ROut"][sel].astype(float)))
    assert scale > 0.03  # the step moved the output
    # float32 onboard against float64 here: agreement to a few parts in 10⁶ of the output
    assert worst < 1e-5 * scale + 1e-7, worst
