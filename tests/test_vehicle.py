"""The event-driven flight software: arming, modes, failsafes, excitation, onboard log."""

import math

import numpy as np
import pytest

from sitl.dataflash import read_log
from sitl.fast import layout as L
from sitl.flight.modes import ALT_HOLD, LAND, LOITER, STABILIZE, SYSTEMID
from sitl.params import ParamStore
from sitl.vehicle import Vehicle


def run_until(v, cond, timeout_s):
    end = v.time_s + timeout_s
    while v.time_s < end:
        v.step()
        if cond():
            return True
    return False


@pytest.fixture
def vehicle(tmp_path):
    store = ParamStore(tmp_path / "params.json")
    store.set("SIM_SENS_NOISE", 0)
    v = Vehicle(store, seed=1, state_dir=tmp_path)
    msgs = []
    v.on_message = lambda sev, text: msgs.append(text)
    v.messages = msgs
    yield v
    v.close()


def sticks(v, roll=1500, pitch=1500, thr=1000, yaw=1500):
    v.set_rc_override([roll, pitch, thr, yaw] + [0] * 14)


def take_off(v, alt=3.0):
    v.set_mode(ALT_HOLD)
    sticks(v, thr=1500)
    assert v.arm() is None
    sticks(v, thr=1800)
    assert run_until(v, lambda: v.state.alt > alt, 15)
    sticks(v, thr=1500)


def test_prearm_refuses_throttle_high_and_force_overrides(vehicle):
    v = vehicle
    v.set_mode(STABILIZE)
    sticks(v, thr=1600)
    v.step()
    why = v.arm()
    assert why and "throttle" in why and not v.armed
    assert v.arm(force=True) is None and v.armed


def test_a_noisy_gyro_at_rest_arms_and_a_turning_vehicle_does_not(tmp_path):
    # SIM_GYR_RND 0.15 rad/s: single samples of the filtered rate pass 10°/s now and then;
    # judged on the rate averaged over STILL_TC_S the vehicle at rest arms every time.
    store = ParamStore(tmp_path / "params.json")
    store.set("SIM_GYR_RND", 0.15)
    v = Vehicle(store, seed=2, state_dir=tmp_path)
    try:
        v.set_mode(STABILIZE)
        sticks(v, thr=1000)
        samples = []
        for _ in range(600):
            v.step()
            samples.append(max(abs(v.state.p), abs(v.state.q), abs(v.state.r)))
            assert v.prearm_failure() is None
        assert max(samples) > math.radians(10)  # the noise the single samples carry
        v._still_rate = math.radians(30)  # as just after a tumble
        assert v.prearm_failure() == "PreArm: gyros not still"
    finally:
        v.close()


def test_takeoff_hover_land_and_auto_disarm(vehicle):
    v = vehicle
    take_off(v)
    assert run_until(v, lambda: False, 3) is False
    assert abs(v.state.alt - v.state.alt_target) < 0.5
    assert v.disarm() == "Disarm refused: flying"
    assert v.set_mode(LAND) is None
    assert run_until(v, lambda: not v.armed, 30)
    assert v.state.on_ground and "Land complete" in v.messages


def test_rc_loss_failsafe_lands_and_disarms(vehicle):
    v = vehicle
    take_off(v)
    # No more overrides: after RC_OVERRIDE_TIME the radio counts as lost.
    assert run_until(v, lambda: v.mode == LAND, v.params["RC_OVERRIDE_TIME"] + 1)
    assert v.failsafe == "radio"
    assert run_until(v, lambda: not v.armed, 40)
    assert v.state.on_ground


def _climb_back(v, alt=3.0):
    v.set_mode(ALT_HOLD)
    sticks(v, thr=1800)
    assert run_until(v, lambda: v.state.alt > alt, 15)
    sticks(v, thr=1500)


def test_gcs_failsafe_clears_when_the_heartbeat_returns_and_triggers_again(vehicle):
    v = vehicle
    v.params.set("FS_GCS_ENABLE", 1)
    v.params.set("RC_OVERRIDE_TIME", -1)
    v.gcs_heartbeat()
    take_off(v)
    timeout = v.params["FS_GCS_TIMEOUT"]
    assert run_until(v, lambda: v.mode == LAND, timeout + 1) and v.failsafe == "gcs"
    assert v.armed and not v.state.on_ground
    v.gcs_heartbeat()
    v.step()
    assert v.failsafe == "" and "Failsafe: GCS back, failsafe cleared" in v.messages
    assert v.mode == LAND  # the ground station picks the next mode
    _climb_back(v)
    # Second loss in the same flight: lands again, down to the ground and disarmed.
    assert run_until(v, lambda: v.mode == LAND, timeout + 1) and v.failsafe == "gcs"
    assert v.messages.count("Failsafe: GCS lost, landing") == 2
    assert run_until(v, lambda: not v.armed, 40) and v.state.on_ground


def test_radio_failsafe_clears_when_overrides_return_and_triggers_again(vehicle):
    v = vehicle
    take_off(v)
    timeout = v.params["RC_OVERRIDE_TIME"]
    assert run_until(v, lambda: v.mode == LAND, timeout + 1) and v.failsafe == "radio"
    sticks(v, thr=1500)
    v.step()
    assert v.failsafe == "" and "Failsafe: radio back, failsafe cleared" in v.messages
    _climb_back(v)
    assert run_until(v, lambda: v.mode == LAND, timeout + 1) and v.failsafe == "radio"
    assert run_until(v, lambda: not v.armed, 40) and v.state.on_ground


def test_override_that_never_times_out_ends_with_its_ground_station(vehicle):
    v = vehicle
    v.params.set("RC_OVERRIDE_TIME", -1)
    assert v.params["FS_GCS_ENABLE"] == 0  # the safety net does not depend on it
    gcs = ("127.0.0.1", 40000)
    v.gcs_heartbeat(gcs)
    v.gcs_heartbeat(("127.0.0.1", 40001))  # another ground station stays alive
    v.set_mode(ALT_HOLD)
    assert v.set_rc_override([1500, 1500, 1500, 1500], gcs)
    assert v.arm() is None
    v.set_rc_override([1500, 1500, 1800, 1500], gcs)
    assert run_until(v, lambda: v.state.alt > 3.0, 15)
    v.set_rc_override([1500, 1500, 1500, 1500], gcs)
    v.gcs_heartbeat(gcs)  # its last word
    t_silent = v.time_s
    assert run_until(v, lambda: v.mode == LAND, v.params["FS_GCS_TIMEOUT"] + 1)
    assert v.time_s - t_silent > v.params["FS_GCS_TIMEOUT"]
    assert any(m.startswith("RC override dropped") for m in v.messages)
    assert v.failsafe == "radio" and v.rc_channels == [0] * 16
    # The silent sender's late overrides are refused; the vehicle lands and disarms.
    assert not v.set_rc_override([1500, 1500, 2000, 1500], gcs)
    assert run_until(v, lambda: not v.armed, 40) and v.state.on_ground


def test_override_from_in_process_caller_never_times_out(vehicle):
    v = vehicle
    v.params.set("RC_OVERRIDE_TIME", -1)
    take_off(v)
    assert not run_until(v, lambda: v.mode != ALT_HOLD, v.params["FS_GCS_TIMEOUT"] + 2)
    assert v.armed and v.failsafe == ""


def test_the_radio_failsafe_is_timed_by_the_override_timeout_only():
    # FS_THR_TIMEOUT was declared and never read; with no receiver, RC_OVERRIDE_TIME is
    # the radio failsafe's timeout (as ArduCopter's docs say of RC-override-only setups).
    assert "FS_THR_TIMEOUT" not in ParamStore()


def test_onboard_excitation_runs_and_returns(vehicle):
    v = vehicle
    v.params.set("RC_OVERRIDE_TIME", -1)
    assert v.start_excitation() is not None  # not flying: refused
    take_off(v)
    for name, value in {
        "SID_AXIS": 1,
        "SID_SIGNAL": 0,
        "SID_MAGNITUDE": 10,
        "SID_T_REC": 12,
        "SID_F_START_HZ": 0.2,
        "SID_F_STOP_HZ": 3,
        "SID_NOISE": 0,
        "SID_POSHOLD": 0,
    }.items():
        assert v.params.set(name, value) is None
    assert v.set_mode(SYSTEMID) is None and v.mode == SYSTEMID
    peak = 0.0
    while v.mode == SYSTEMID and v.time_s < 60:
        v.step()
        peak = max(peak, abs(v.state.roll_des))
    assert v.mode == ALT_HOLD and "SystemID: finished" in v.messages
    assert peak == pytest.approx(math.radians(10), rel=0.02)


def test_loiter_holds_its_position_again_after_an_excitation_that_ended_by_itself(vehicle):
    # In a steady wind the excitation's slower position hold (SID_POSHOLD) lets the vehicle
    # drift downwind; once the excitation ends LOITER brings it back over the held point.
    v = vehicle
    v.params.set("RC_OVERRIDE_TIME", -1)
    v.params.set("SIM_WIND_SPD", 5.0)
    take_off(v)
    assert v.set_mode(LOITER) is None
    run_until(v, lambda: False, 15.0)
    held = v.last_record[L.R_TRUTH : L.R_TRUTH + 2].copy()
    for name, value in {"SID_AXIS": 10, "SID_SIGNAL": 1, "SID_MAGNITUDE": 1, "SID_DBL_T": 2,
                        "SID_NOISE": 0, "SID_POSHOLD": 1, "SID_POS_SCALE": 0.3}.items():  # fmt: skip
        assert v.params.set(name, value) is None
    assert v.set_mode(SYSTEMID) is None
    assert run_until(v, lambda: v.mode != SYSTEMID, 30.0) and v.mode == LOITER
    carried = np.hypot(*(v.last_record[L.R_TRUTH : L.R_TRUTH + 2] - held))
    run_until(v, lambda: False, 20.0)
    back = np.hypot(*(v.last_record[L.R_TRUTH : L.R_TRUTH + 2] - held))
    assert carried > 3.0 and back < 1.0, (carried, back)


def test_log_per_arm_cycle_reads_back(vehicle, tmp_path):
    v = vehicle
    v.params.set("RC_OVERRIDE_TIME", -1)
    take_off(v)
    sticks(v, roll=1700, thr=1500)
    run_until(v, lambda: False, 2)
    sticks(v, thr=1500)
    v.set_mode(LAND)
    assert run_until(v, lambda: not v.armed, 40)
    logs = v.log_store.list()
    assert len(logs) == 1
    data = read_log(v.log_store.path(logs[0][0]))
    att, simt, vctl = data["ATT"], data["SIMT"], data["VCTL"]
    assert len(att["Roll"]) > 100
    # Degrees in ATT, radians in the truth record, same period.
    np.testing.assert_allclose(np.radians(att["Roll"]), simt["Roll"], atol=math.radians(2))
    assert np.max(att["DesRoll"]) == pytest.approx(0.4 * v.params["ANGLE_MAX"], rel=1e-3)
    assert np.all(np.abs(vctl["Up"]) <= v.params["ATC_OUT_MAX"] + 1e-3)
    assert "PARM" in data and "MODE" in data


def _pitch_step_excitation(v, limit_deg):
    # A 15° pitch-angle step: the default rate loop brings the angle up slowly, so the
    # command error averaged over a second reaches several degrees before it shrinks.
    for name, value in {
        "SID_AXIS": 2,
        "SID_SIGNAL": 2,
        "SID_MAGNITUDE": 15,
        "SID_T_REC": 6,
        "SID_NOISE": 0,
        "SID_POSHOLD": 0,
        "SID_ANG_ERR": limit_deg,
    }.items():
        assert v.params.set(name, value) is None, name
    assert v.set_mode(SYSTEMID) is None


def test_excitation_stops_when_the_attitude_strays_from_its_command(vehicle):
    v = vehicle
    v.params.set("RC_OVERRIDE_TIME", -1)
    take_off(v)
    t0 = v.time_s
    _pitch_step_excitation(v, limit_deg=4)
    assert run_until(v, lambda: v.mode != SYSTEMID, 10)
    assert v.mode == ALT_HOLD and v.time_s - t0 < 6.0  # before the step's 6 s were up
    (text,) = [m for m in v.messages if m.startswith("SystemID: stopped")]
    assert "pitch" in text and "SID_ANG_ERR 4" in text


def test_excitation_guard_leaves_a_followed_command_alone(vehicle):
    v = vehicle
    v.params.set("RC_OVERRIDE_TIME", -1)
    take_off(v)
    _pitch_step_excitation(v, limit_deg=20)
    assert run_until(v, lambda: v.mode != SYSTEMID, 10)
    assert "SystemID: finished" in v.messages
    assert not any(m.startswith("SystemID: stopped") for m in v.messages)


def test_schedule_changes_are_limited_while_armed(vehicle):
    v = vehicle
    p = v.params
    # on the ground anything in range; the factor is 1 at 0.25 throttle with c1 0
    assert p.set("ATC_GS_ENABLE", 1) is None and p.set("ATC_GS_THR_REF", 0.25) is None
    take_off(v)  # hovers at 0.4-0.6 throttle: d = 0.15-0.35
    why = p.set("ATC_GS_C1", -4.0)  # the rate gains ×2.5 (its limit) at once
    assert why and "refused while armed" in why and "×2.50" in why, why
    assert p["ATC_GS_C1"] == 0.0
    assert p.set("ATC_GS_C1", -1.0) is None  # ×1.4
    assert p.set("ATC_GS_ENABLE", 0) is None  # back to ×1: within ×2
    assert run_until(v, lambda: False, 2.0) is False and v.armed
    assert abs(v.state.roll) < 0.05 and abs(v.state.pitch) < 0.05


def test_gain_steps_are_limited_while_armed(vehicle):
    v = vehicle
    p = v.params
    take_off(v)
    for name, value in [
        ("ATC_RAT_RLL_P", 1000.0),  # the top of the range: flipped the vehicle
        ("ATC_RAT_RLL_D", 0.0),
        ("ATC_RAT_RLL_D", 1000.0),  # rocked it ±22°
        ("ATC_RAT_PIT_P", p["ATC_RAT_PIT_P"] / 2.5),
        ("ATC_ANG_RLL_P", 50.0),
        ("ATC_RAT_YAW_I", p["ATC_RAT_YAW_P"] * 1.1),  # from 0: at most the P gain
    ]:
        old = p[name]
        why = p.set(name, value)
        assert why and "refused while armed" in why, (name, value, why)
        assert p[name] == old
    assert p.set("ATC_RAT_RLL_P", p["ATC_RAT_RLL_P"] * 1.9) is None
    assert p.set("ATC_RAT_RLL_D", p["ATC_RAT_RLL_D"] * 0.6) is None
    assert p.set("ATC_RAT_RLL_I", p["ATC_RAT_RLL_P"]) is None
    assert p.set("ATC_RAT_RLL_I", 0.0) is None
    assert p.set("ATC_RATE_MAX", 700.0) is None  # not a gain: the range applies
    # Hard stick inputs with the new gains are far from a crash (FS_CRASH_CHECK).
    sticks(v, roll=2000, thr=1500)
    assert not run_until(v, lambda: not v.armed, 3)
    sticks(v, thr=1500)
    assert not run_until(v, lambda: not v.armed, 2)
    v.set_mode(LAND)
    assert run_until(v, lambda: not v.armed, 40)
    assert p.set("ATC_RAT_RLL_P", 1000.0) is None  # on the ground, the whole range


def test_physics_that_cannot_hover_is_refused(vehicle):
    v = vehicle
    p = v.params
    why = p.set("SIM_MASS", 20.0)
    assert why and "cannot hover" in why and p["SIM_MASS"] == 2.1
    assert "cannot hover" in p.set("SIM_BATT_V", 5.0)
    # A change that needs another first: the order of one update does not matter.
    assert "cannot hover" in p.set("SIM_MASS", 3.5)
    assert p.update({"SIM_MASS": 3.5, "SIM_BATT_V": 16.8}) == {}
    assert p["SIM_MASS"] == 3.5


def _upset(v):
    """A violent upset at 3 m (a collision): nearly inverted, the estimate too."""
    from sitl.fast import layout as L

    v.core.x[6] = 0.95 * math.pi
    v.core.cm[L.CM_ROLL] = 0.95 * math.pi


@pytest.mark.parametrize("check", [1, 0])
def test_crash_check_disarms_a_vehicle_that_lost_its_attitude(vehicle, check):
    v = vehicle
    v.params.set("RC_OVERRIDE_TIME", -1)
    v.params.set("FS_CRASH_CHECK", check)
    take_off(v)
    assert not run_until(v, lambda: not v.armed, 5)
    _upset(v)
    disarmed = run_until(v, lambda: not v.armed, 10)
    if check:
        assert disarmed
        assert any(m.startswith("Crash: disarming") for m in v.messages)
    else:
        assert not disarmed and v.armed
