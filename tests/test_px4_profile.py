"""The PX4 profile's pure parts: recognition, modes, the bytewise integer encoding,
MANUAL_CONTROL sticks, its flight parameters, and the udpout local port."""

from __future__ import annotations

import math
import struct

import pytest

from hexagcs.autopilots import PX4, Generic, Identity, profile_for
from hexagcs.autopilots.px4 import failsafe
from hexagcs.autopilots.px4.modes import MODES, custom_mode, set_mode_params, split
from hexagcs.link.address import parse_address
from hexagcs.link.mav import M
from hexagcs.params import decode_value, encode_value
from hexagcs.rc import Sticks

INT32 = M.MAV_PARAM_TYPE_INT32
REAL32 = M.MAV_PARAM_TYPE_REAL32


def test_recognised_from_autopilot_12_and_its_parameters():
    markers = frozenset({"SYS_AUTOSTART"})
    assert isinstance(profile_for(Identity(12, 2, "1.15.4", markers=markers)), PX4)
    # The same parameter on an ArduPilot vehicle is not PX4.
    assert isinstance(profile_for(Identity(3, 2, markers=markers)), Generic)
    assert not isinstance(profile_for(Identity(12, 2)), PX4)


def test_modes_carry_main_and_sub_mode():
    assert MODES["POSCTL"] == 3 << 16
    assert MODES["AUTO.LOITER"] == 4 << 16 | 3 << 24
    assert split(MODES["AUTO.LAND"]) == (4, 6)
    assert set_mode_params(MODES["AUTO.RTL"]) == (1.0, 4.0, 5.0)
    assert set_mode_params(custom_mode(5)) == (1.0, 5.0, 0.0)
    assert PX4().mode_command(MODES["ALTCTL"]) == (1.0, 2.0, 0.0)


@pytest.mark.parametrize("value", [0, 1, -1, 131, 2**31 - 1, -(2**31), 16777217])
def test_int32_travels_bytewise(value):
    carried = encode_value(value, INT32, "bytewise")
    wire = struct.pack("<f", carried)
    assert wire == struct.pack("<i", value)
    assert decode_value(wire, INT32, "bytewise") == value
    # Read as ArduPilot casts them, the same bytes are another number entirely.
    assert value in (0,) or decode_value(wire, INT32, "cast") != value


def test_bytewise_refuses_what_a_float_cannot_carry():
    with pytest.raises(ValueError, match="whole number"):
        encode_value(1.5, INT32, "bytewise")
    with pytest.raises(ValueError, match="range"):
        encode_value(2**31, INT32, "bytewise")
    with pytest.raises(ValueError, match="signalling NaN"):
        encode_value(0x7F800001, INT32, "bytewise")
    assert encode_value(0.16, REAL32, "bytewise") == 0.16
    assert math.isclose(
        decode_value(struct.pack("<f", 0.16), REAL32, "bytewise"), 0.16, rel_tol=1e-7
    )


def test_sticks_as_manual_control():
    s = Sticks()
    s.set(roll=0.5, pitch=0.25, yaw=-1.0, throttle=0.8)
    # x is forward stick (nose down): a nose-up pitch stick is negative x.
    assert s.manual_control() == (-250, 500, 800, -1000)


def test_flight_parameters_land_it_when_the_ground_station_vanishes():
    defaults = {
        "NAV_RCL_ACT": 2.0,
        "NAV_DLL_ACT": 0.0,
        "COM_OBL_RC_ACT": 0.0,
        "COM_RCL_EXCEPT": 0.0,
        "COM_RC_IN_MODE": 1.0,
    }
    assert PX4().flight_params(defaults) == {
        "NAV_RCL_ACT": 3.0,
        "NAV_DLL_ACT": 3.0,
        "COM_OBL_RC_ACT": 4.0,
    }
    rc_only = dict(defaults, COM_RC_IN_MODE=0.0, COM_RCL_EXCEPT=2.0)
    assert failsafe.flight_params(rc_only)["COM_RC_IN_MODE"] == 2.0
    assert failsafe.flight_params(rc_only)["COM_RCL_EXCEPT"] == 0.0
    assert failsafe.flight_params({"NAV_DLL_ACT": 3.0}) == {}
    # Ten times faster than real time it waits 10 wall seconds armed for the take-off.
    assert failsafe.flight_params({"COM_DISARM_PRFLT": 10.0}, speed=9.6) == {
        "COM_DISARM_PRFLT": 96.0
    }
    assert failsafe.flight_params({"COM_DISARM_PRFLT": 10.0}, speed=1.0) == {}


def test_arming_throttle_per_mode():
    assert PX4().arming_throttle("POSCTL") == 0.5
    assert PX4().arming_throttle("ACRO") == 0.0


def test_udpout_with_a_local_port():
    a = parse_address("udpout:127.0.0.1:18571:24571")
    assert (a.scheme, a.port, a.local_port) == ("udpout", 18571, 24571)
    assert parse_address("udpout:127.0.0.1:18571").local_port == 0


def test_a_slow_ground_station_gets_two_wall_seconds_before_the_stick_loss_lands_it():
    # PX4's SITL scaled COM_RC_LOSS_T 0.5 s by its speed 10 to 5 s of its own time.
    assert failsafe.flight_params({"COM_RC_LOSS_T": 5.0}, speed=9.6) == {"COM_RC_LOSS_T": 19.2}
    assert failsafe.flight_params({"COM_RC_LOSS_T": 0.5}, speed=1.0) == {}
    assert failsafe.flight_params({"COM_RC_LOSS_T": 5.0}, speed=40.0) == {
        "COM_RC_LOSS_T": failsafe.COM_RC_LOSS_T_MAX
    }


def test_acro_stick_inverts_pxs_superexpo_curve():
    from hexagcs.autopilots.px4.profile import superexpo

    px4 = PX4()
    # its SITL's SIH airframe: 100°/s at full stick, linear
    linear = {"MC_ACRO_R_MAX": 100.0, "MC_ACRO_EXPO": 0.0, "MC_ACRO_SUPEXPO": 0.0}
    assert px4.rate_stick("roll", 30.0, linear) == pytest.approx(0.3, abs=1e-9)
    assert px4.rate_stick("roll", -30.0, linear) == pytest.approx(-0.3, abs=1e-9)
    assert px4.rate_stick("roll", 0.0, linear) == 0.0
    assert px4.rate_stick("roll", 500.0, linear) == pytest.approx(1.0, abs=1e-9)
    # PX4's defaults on a real vehicle: 720°/s, expo 0.69, super-expo 0.7
    curved = {"MC_ACRO_P_MAX": 720.0, "MC_ACRO_EXPO": 0.69, "MC_ACRO_SUPEXPO": 0.7}
    for rate in (5.0, 30.0, 200.0, -90.0):
        x = px4.rate_stick("pitch", rate, curved)
        assert math.copysign(720.0 * superexpo(abs(x), 0.69, 0.7), x) == pytest.approx(
            rate, abs=1e-6
        )
    yaw = {"MC_ACRO_Y_MAX": 100.0, "MC_ACRO_EXPO_Y": 0.5, "MC_ACRO_SUPEXPOY": 0.0}
    x = px4.rate_stick("yaw", 40.0, yaw)
    assert 100.0 * superexpo(x, 0.5, 0.0) == pytest.approx(40.0, abs=1e-6)


def test_campaign_logs_the_identification_topics_and_leaves_a_mission_its_own():
    from hexagcs.autopilots.px4.profile import CAMPAIGN_LOG_PROFILE

    assert CAMPAIGN_LOG_PROFILE == 24  # bits 3 (system identification) and 4 (high rate)
    px4 = PX4()
    assert px4.campaign_params({"SDLOG_PROFILE": 131.0}, None) == {"SDLOG_PROFILE": 24.0}
    assert px4.campaign_params({"SDLOG_PROFILE": 24.0}, None) == {}
    chosen = type("M", (), {"params": {"SDLOG_PROFILE": 9.0}})()
    assert px4.campaign_params({"SDLOG_PROFILE": 131.0}, chosen) == {}


def test_the_design_loop_runs_at_the_rate_the_ulog_held_the_torque_at():
    from hexagcs.tune.checks import OnboardLoop

    px4 = PX4()
    loop = px4.tuning_loop({"IMU_GYRO_RATEMAX": 800.0})
    assert loop.rate_hz == 800.0
    assert px4.logged_loop(loop, [250.0, 250.0]).rate_hz == 250.0
    assert px4.logged_loop(loop, []).rate_hz == 800.0
    # never faster than the parameter caps it
    assert px4.logged_loop(OnboardLoop(rate_hz=400.0), [1000.0]).rate_hz == 400.0
