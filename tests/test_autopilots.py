"""Autopilot profiles: pure parts (versions, ArduCopter's throttle curve, SID_* values)
and the identification of a real hexa-sitl."""

from __future__ import annotations

import asyncio

import pytest

from hexagcs.autopilots import ArduCopter, Generic, HexaSitl, Identity, profile_for
from hexagcs.autopilots.arducopter import pilot_throttle, stick_input_for
from hexagcs.autopilots.base import custom_version_text, version_text
from hexagcs.campaigns.mission import Manoeuvre
from hexagcs.vehicle import connect


def test_version_and_custom_version_text():
    assert version_text(0x04070000) == "4.7.0-dev"
    assert version_text(0x040600FF) == "4.6.0"
    assert version_text(0x010E03C0) == "1.14.3-rc"
    assert custom_version_text([54, 100, 50, 100, 100, 99, 50, 54]) == "6d2ddc26"
    assert custom_version_text([0] * 8) == ""


def test_profile_from_markers_and_heartbeat():
    ap = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA, what both report
    assert isinstance(profile_for(Identity(ap, 13, markers=frozenset({"LOG_SIM_TRUTH"}))), HexaSitl)
    assert isinstance(
        profile_for(Identity(ap, 13, markers=frozenset({"FORMAT_VERSION"}))), ArduCopter
    )
    # PX4 has no profile yet, nor a vehicle that answers no marker
    assert isinstance(profile_for(Identity(12, 2)), Generic)
    assert profile_for(Identity(12, 2)).name == "PX4"
    assert isinstance(profile_for(Identity(ap, 13)), Generic)


def test_arducopter_throttle_curve_puts_hover_at_mid_stick_and_inverts():
    for hover in (0.2, 0.39, 0.5, 0.65):  # beyond 0.6875 the expo is clamped
        assert pilot_throttle(0.5, hover) == pytest.approx(hover, abs=1e-6)
        for thr in (0.1, 0.3, hover, 0.8):
            assert pilot_throttle(stick_input_for(thr, hover), hover) == pytest.approx(
                thr, abs=1e-6
            )
    ac = ArduCopter()
    params = {"MOT_THST_HOVER": 0.39, "RC3_MIN": 1000, "RC3_MAX": 2000, "RC3_DZ": 30}
    # mid of the range beyond the dead zone: 1030 + 0.5 * 970 µs
    assert ac.throttle_stick_for(0.39, params) == pytest.approx(0.515, abs=1e-6)


def test_arducopter_sid_values_axis_first_and_units():
    m = Manoeuvre("r", "roll", "output", "chirp", amplitude=5.0, duration_s=20.0, f_start_hz=0.5)
    groups = ArduCopter().sid_param_groups(m)
    assert groups[0] == {"SID_AXIS": 10.0}
    assert groups[1]["SID_MAGNITUDE"] == pytest.approx(0.05)  # 5 % as a fraction of output
    assert groups[1]["SID_T_REC"] == 20.0
    y = Manoeuvre("y", "yaw", "rate", "chirp", amplitude=30.0, duration_s=20.0, f_start_hz=0.5)
    assert ArduCopter().sid_param_groups(y)[0] == {"SID_AXIS": 9.0}
    assert HexaSitl().sid_param_groups(y)[0]["SID_AXIS"] == 3.0
    long = Manoeuvre("l", "roll", "rate", "chirp", amplitude=30, duration_s=300.0, f_start_hz=0.5)
    assert any("255" in p for p in ArduCopter().sid_problems(long))
    assert HexaSitl().sid_problems(long) == []
    dbl = Manoeuvre("d", "roll", "rate", "doublet", amplitude=30, duration_s=6.0)
    assert any("chirps only" in p for p in ArduCopter().sid_problems(dbl))


def test_arducopter_campaign_logging_sets_the_fast_attitude_bit():
    # 180222 is ArduCopter's default: ATTITUDE_MED and PID on, ATTITUDE_FAST off
    assert ArduCopter().campaign_params({"LOG_BITMASK": 180222}, None) == {"LOG_BITMASK": 180223.0}
    assert ArduCopter().campaign_params({"LOG_BITMASK": 180223}, None) == {}


def test_hexa_sitl_is_identified(sitl):
    async def go():
        v = await connect(f"udpout:127.0.0.1:{sitl.port}", timeout=60)
        try:
            return v.profile
        finally:
            await v.close()

    profile = asyncio.run(go())
    assert isinstance(profile, HexaSitl)
    assert profile.label == "hexa-sitl 0.1.0"


def test_what_a_generic_profile_does_not_know_is_a_one_line_refusal():
    from hexagcs.errors import EXIT_REFUSED, UnsupportedError

    generic = profile_for(Identity(12, 2))  # PX4 on a quadrotor: no profile of its own yet
    for ask in (
        lambda: generic.rate_gain_names("roll"),
        lambda: generic.sid_param_groups(None),
        lambda: generic.log_signals(),
        lambda: generic.angle_max_deg({}),
        lambda: generic.rate_stick("roll", 20.0, {}),
    ):
        with pytest.raises(UnsupportedError) as exc:
            ask()
        assert exc.value.exit_code == EXIT_REFUSED
        text = str(exc.value)
        assert "\n" not in text and "hexagcs does not know" in text and "ArduCopter" in text


def test_hexa_sitl_keeps_a_stalled_ground_station_s_sticks_until_its_heartbeat_failsafe():
    # Far faster than real time the override timeout (3 s of vehicle time) is tens of
    # milliseconds: on both paths the sticks are kept until the heartbeat's failsafe lands
    # the vehicle, which still covers a ground station that dies.
    from hexagcs.autopilots import HexaSitl

    for path in ("onboard", "pilot"):
        values, why = HexaSitl().flight_failsafe({}, path)
        assert values == {"FS_GCS_ENABLE": 1.0, "RC_OVERRIDE_TIME": -1.0}, path
        assert "FS_GCS_TIMEOUT" in why and "overrides kept" in why
