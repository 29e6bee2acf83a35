"""Target shaping from the identified plant: ArduCopter's acceleration limits, and the
derivative filter a design may fly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexagcs.autopilots.arducopter.controller import (
    ACCEL_OUTPUT_SHARE,
    CDEG,
    accel_limit_params,
    derivative_filter_choices,
)
from hexagcs.autopilots.loops import settings_choices, target_shaping
from hexagcs.tune.plant import Plant
from hexagcs.tune.shaping import acceleration_limit, peak_acceleration_per_output


def test_peak_acceleration_of_a_first_order_lag_is_its_gain_over_its_time_constant():
    k, tau = 7.0, 0.5
    plant = Plant([k], [tau, 1.0], 0.004)
    assert peak_acceleration_per_output(plant) == pytest.approx(k / tau, rel=1e-3)


def test_peak_acceleration_of_two_lags_is_where_the_impulse_response_turns():
    k, p1, p2 = 12640.0, 6.0, 28.0
    plant = Plant([k], np.polymul([1.0, p1], [1.0, p2]), 0.0)
    t_peak = math.log(p2 / p1) / (p2 - p1)
    expected = k / (p2 - p1) * (math.exp(-p1 * t_peak) - math.exp(-p2 * t_peak))
    assert peak_acceleration_per_output(plant) == pytest.approx(expected, rel=1e-3)


def test_a_model_with_as_many_zeros_as_poles_gives_no_acceleration():
    plant = Plant([2.0, 1.0], [0.1, 1.0], 0.0)
    assert math.isnan(peak_acceleration_per_output(plant))
    assert acceleration_limit(plant, 0.25, 0.0, 100.0) is None
    params, notes = accel_limit_params("roll", plant)
    assert params == {} and "no acceleration per output" in notes[0]


def test_acceleration_limit_is_the_share_within_the_range():
    plant = Plant([40.0], [0.5, 1.0], 0.0)  # 80 rad/s² per unit of output
    inside = acceleration_limit(plant, 0.25, 1.0, 100.0)
    assert inside.value == pytest.approx(20.0, rel=1e-3) and inside.bounded == ""
    high = acceleration_limit(plant, 0.25, 1.0, 10.0)
    assert high.value == 10.0 and high.bounded == "max"
    assert high.model == pytest.approx(20.0, rel=1e-3)
    low = acceleration_limit(plant, 0.25, 30.0, 100.0)
    assert low.value == 30.0 and low.bounded == "min"
    with pytest.raises(ValueError, match="share"):
        acceleration_limit(plant, 0.0, 1.0, 10.0)
    with pytest.raises(ValueError, match="range"):
        acceleration_limit(plant, 0.25, 10.0, 1.0)


def test_arducopter_accel_limits_in_its_units_and_range():
    # A yaw as weak as ArduCopter's SITL hexarotor's: 7.1/(0.53 s + 1), 13.4 rad/s² per unit
    yaw = Plant([7.1], [0.53, 1.0], 0.004)
    params, notes = accel_limit_params("yaw", yaw)
    expected = ACCEL_OUTPUT_SHARE * 7.1 / 0.53 * CDEG
    assert params["ATC_ACCEL_Y_MAX"] == pytest.approx(expected, abs=50.0)
    assert 9000.0 < params["ATC_ACCEL_Y_MAX"] < 72000.0
    assert "ATC_ACCEL_Y_MAX" in notes[0] and "documented" not in notes[0]
    # roll with the authority of a small copter: cut at the documented 180 000 cdeg/s²
    roll = Plant([46822.0], [1.0, 132.1, 269.2], 0.00375)
    params, notes = accel_limit_params("roll", roll)
    assert params == {"ATC_ACCEL_R_MAX": 180000.0} and "documented range" in notes[0]
    # a sluggish one gets ArduPilot's "very slow" at the least
    params, _ = accel_limit_params("pitch", Plant([1.0], [1.0, 1.0], 0.0))
    assert params == {"ATC_ACCEL_P_MAX": 30000.0}


def test_only_arducopter_shapes_its_targets():
    plant = Plant([40.0], [0.5, 1.0], 0.0)
    assert target_shaping("hexa-sitl", "roll", plant) == ({}, [])
    assert target_shaping("px4", "roll", plant) == ({}, [])
    assert set(target_shaping("arducopter", "roll", plant)[0]) == {"ATC_ACCEL_R_MAX"}


def test_derivative_filter_choices_do_not_follow_the_vehicles():
    assert derivative_filter_choices(20.0, 400.0, "roll") == [20.0, 40.0]
    assert derivative_filter_choices(None, 400.0, "pitch") == [20.0, 40.0]
    # a value an earlier design chose does not move the choices (no 40 → 80 → 100 Hz)
    assert derivative_filter_choices(40.0, 400.0, "roll") == [20.0, 40.0]
    assert derivative_filter_choices(80.0, 400.0, "roll") == [20.0, 40.0]
    assert derivative_filter_choices(20.0, 120.0, "roll") == [20.0, 30.0]  # ≤ a quarter
    assert derivative_filter_choices(0.0, 400.0, "yaw") == [0.0]  # off stays off
    choices = settings_choices("arducopter", {"fltd_hz": 20.0, "flte_hz": 0.0}, 400.0, "roll")
    assert choices == [{"fltd_hz": 20.0, "flte_hz": 0.0}, {"fltd_hz": 40.0, "flte_hz": 0.0}]
    assert settings_choices("px4", {"ff": 0.1}, 400.0, "roll") == [{"ff": 0.1}]
