"""Amplitudes and the excitation's position hold chosen from the vehicle (pure functions),
and what each autopilot's profile makes of its reported hover throttle."""

import math

import pytest

from hexagcs.autopilots import profile_by_key
from hexagcs.campaigns.amplitude import (
    GUARD_RETRIES,
    HEADROOM_MIN,
    HEADROOM_REF,
    HEIGHT_LOSS_MIN_M,
    HEIGHT_LOSS_SHARE,
    HOLD_DRIFT_SHARE,
    after_guard,
    headroom_scale,
    height_floor,
    hold_scale,
    hover_problem,
)


def test_a_vehicle_with_the_reference_headroom_or_more_flies_the_mission_as_written():
    assert headroom_scale(HEADROOM_REF) == 1.0
    assert headroom_scale(0.46) == 1.0  # hexa-sitl's nominal hover


def test_less_headroom_scales_the_amplitude_in_proportion():
    # hexa-sitl on a nearly empty 3S pack hovers at 88 % of its rotors' range
    assert headroom_scale(0.12) == pytest.approx(0.12 / HEADROOM_REF)
    assert headroom_scale(0.12) < headroom_scale(0.25) < 1.0


def test_almost_no_headroom_excites_nothing():
    # 30 % heavier on the same pack: a hover at 99 % of the rotors' range
    assert headroom_scale(0.009) == 0.0
    assert headroom_scale(HEADROOM_MIN * 0.99) == 0.0
    assert headroom_scale(float("nan")) == 0.0


def test_a_steady_hover_passes_and_an_oscillating_altitude_hold_does_not():
    steady = [0.10, 0.12, 0.14, 0.11, 0.13, 0.09, 0.15, 0.12]
    still = [0.05, -0.04, 0.1, -0.08, 0.02, 0.0, -0.03, 0.06]
    assert hover_problem(steady, still) is None
    # the throttle end to end (hexa-sitl with three times the motor lag, default gains)
    swinging = [0.0, 1.0, 0.05, 0.95, 0.0, 1.0, 0.1, 0.9, 0.0, 1.0]
    why = hover_problem(swinging, still + still[:2])
    assert why and "not steady" in why and "altitude hold" in why
    # a smaller throttle swing, the height going up and down at 2 m/s (PSC_ACCZ_K halved)
    bobbing = [0.25, 0.5, 0.8, 0.55, 0.3, 0.45, 0.75, 0.6, 0.3, 0.5]
    climb = [2.0, 1.0, -1.5, -2.2, -0.5, 1.8, 2.4, 0.2, -1.9, -1.2]
    assert hover_problem(bobbing, climb) and hover_problem(bobbing, still + still[:2]) is None
    assert hover_problem([0.0, 1.0], [0.0, 2.0]) is None  # too few reports to judge


def test_the_guard_halves_the_amplitude_a_limited_number_of_times():
    scale, retries = 1.0, 0
    while (nxt := after_guard(scale, retries)) is not None:
        assert nxt == pytest.approx(scale / 2)
        scale, retries = nxt, retries + 1
    assert retries == GUARD_RETRIES
    assert scale == pytest.approx(0.5**GUARD_RETRIES)


def test_hold_scale_keeps_the_steady_offset_within_its_share_of_the_drift_limit():
    lean = math.radians(3.0)
    kp, kv, drift = 0.5, 1.0, 50.0
    s = hold_scale(lean, kp, kv, drift, now=0.3)
    # the loop's acceleration at the offset d balances the wind's g·tan(lean)
    d = 9.80665 * math.tan(lean) / (s * kv * s * kp)
    assert d == pytest.approx(HOLD_DRIFT_SHARE * drift, rel=1e-6)
    assert s > 0.3


def test_hold_scale_never_lowers_the_vehicles_own_nor_exceeds_loiter():
    assert hold_scale(0.0, 0.5, 1.0, 50.0, now=0.3) == 0.3  # calm air
    assert hold_scale(math.radians(40.0), 0.5, 1.0, 5.0, now=0.3) == 1.0
    assert hold_scale(float("nan"), 0.5, 1.0, 50.0, now=0.3) == 0.3


def test_headroom_from_each_autopilots_reported_throttle():
    # hexa-sitl reports Uw of (4.12): a rotor is commanded 50 % + Uw/2 of its range
    sitl = profile_by_key("hexa_sitl")
    assert sitl.thrust_headroom(0.0884) == pytest.approx((1 - 0.0884) / 2)
    assert sitl.thrust_headroom(0.98) < HEADROOM_MIN
    # ArduCopter reports the motors' throttle itself
    assert profile_by_key("arducopter").thrust_headroom(0.4) == pytest.approx(0.6)


def test_hexa_sitl_raises_its_excitation_position_hold_in_wind_only():
    sitl = profile_by_key("hexa_sitl")
    params = {"SID_POSHOLD": 1.0, "SID_POS_SCALE": 0.3, "PSC_POSXY_P": 0.5, "PSC_VELXY_P": 1.0}
    assert sitl.excitation_hold(params, math.radians(0.2), 50.0) == {}
    hold = sitl.excitation_hold(params, math.radians(3.0), 50.0)
    assert 0.3 < hold["SID_POS_SCALE"] <= 1.0
    assert sitl.excitation_hold({**params, "SID_POSHOLD": 0.0}, math.radians(3.0), 50.0) == {}
    assert profile_by_key("arducopter").excitation_hold(params, math.radians(3.0), 50.0) == {}


def test_the_height_an_excitation_may_lose_goes_with_the_missions_altitude():
    assert height_floor(10.2, 10.0) == pytest.approx(10.2 - HEIGHT_LOSS_SHARE * 10.0)
    assert height_floor(2.1, 1.0) == pytest.approx(2.1 - HEIGHT_LOSS_MIN_M)


def test_hexa_sitl_holds_harder_in_flight_below_the_swept_band():
    sitl = profile_by_key("hexa_sitl")
    params = {"SID_POSHOLD": 1.0, "SID_POS_SCALE": 0.3, "PSC_VELXY_P": 1.0}
    assert sitl.excitation_hold_stronger(params) == {"SID_POS_SCALE": 0.6}
    # its velocity loop at 0.1 Hz (0.628 rad/s) at most, the sweeps' usual lowest frequency
    top = sitl.excitation_hold_stronger({**params, "SID_POS_SCALE": 0.6})
    assert top == {"SID_POS_SCALE": pytest.approx(0.628, abs=1e-3)}
    assert sitl.excitation_hold_stronger({**params, **top}) == {}
    assert sitl.excitation_hold_stronger({**params, "SID_POSHOLD": 0.0}) == {}
    assert profile_by_key("arducopter").excitation_hold_stronger(params) == {}
