"""ACRO's rate target between the stick and the rate loop, against what ArduCopter logged.

``tests/data/arducopter_sitl_acro_verify_roll.npz`` is a verification roll step that
hexagcs flew on ArduCopter's SITL (a 20°/s stick step in ACRO, ATC_ACCEL_R_MAX 180000,
ATC_ANG_RLL_P 4.5, INS_GYRO_FILTER 20, ACRO_RP_RATE_TC 0): the rate RATE.R (``y``) and the
target RATE.RDes (``ref``) at the 400 Hz loop rate.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from hexagcs.autopilots.arducopter.acro import AcroTarget, acro_axis, acro_step, sqrt_controller
from hexagcs.autopilots.arducopter.controller import ACPID, ACPIDGains
from hexagcs.tune.autotune import step_from_record
from hexagcs.tune.controllers.base import simulate_step
from hexagcs.tune.plant import Plant

STEP = Path(__file__).parent / "data" / "arducopter_sitl_acro_verify_roll.npz"
FLOWN = {
    "ATC_ACCEL_R_MAX": 180000.0,
    "ATC_ANG_RLL_P": 4.5,
    "INS_GYRO_FILTER": 20.0,
    "ACRO_RP_RATE_TC": 0.0,
    "ATC_RATE_FF_ENAB": 1.0,
    "ACRO_OPTIONS": 0.0,
}


def _targets(acro, t, y, ref):
    """ACRO's targets for the logged rate, the stick stepping where the target moved."""
    k0 = int(np.flatnonzero(np.abs(ref) > 0.05 * np.max(np.abs(ref)))[0])
    stick = np.where(np.arange(t.size) >= k0, math.radians(20.0), 0.0)
    shaper = AcroTarget(acro, stick, float(t[1] - t[0]))
    for k in range(t.size):
        shaper(k, float(y[k]))
    err = np.degrees(np.asarray(shaper.targets) - ref)[max(k0 - 5, 0) : k0 + 120]
    return float(np.sqrt(np.mean(err**2)))


def test_acro_gives_the_rate_loop_the_target_arducopter_logged():
    z = np.load(STEP)
    t, y, ref = z["t"], z["y"], z["ref"]
    acro = acro_axis(FLOWN, "roll")
    assert math.isclose(acro.accel_max, math.radians(1800.0))
    # the shaped stick plus the attitude correction, from the logged rate: within a few
    # hundredths of a degree per second of RATE.RDes over the step's first 300 ms
    assert _targets(acro, t, y, ref) < 0.2
    # the attitude EKF's lead on the filtered gyro is part of it ...
    assert _targets(dataclasses.replace(acro, gyro_filter_hz=0.0), t, y, ref) > 0.5
    # ... and so is the correction: the logged target rose above the stick's 20°/s
    assert _targets(dataclasses.replace(acro, attitude_correction=False), t, y, ref) > 0.25
    assert np.degrees(np.max(ref)) > 20.5


def test_the_square_root_controller_is_linear_near_zero_and_bounded_by_one_period():
    assert sqrt_controller(0.01, 4.5, 10.0, 0.0025) == 0.045
    # beyond accel/P² the rate that stops at that deceleration
    far = sqrt_controller(2.0, 4.5, 10.0, 0.0025)
    assert math.isclose(far, math.sqrt(2 * 10.0 * (2.0 - 10.0 / 4.5**2 / 2)))
    assert sqrt_controller(-1e-4, 4.5, 0.0, 0.01) == -1e-4 * 4.5
    assert sqrt_controller(1e-4, 1000.0, 0.0, 0.0025) == 1e-4 / 0.0025


def test_acro_steps_overshoot_more_than_the_rate_loop_alone():
    # the roll model and gains of that flight (process P2 from a SYSTEMID campaign)
    plant = Plant((45387.9,), (1.0, 126.31, 263.51), 0.00375)
    gains = ACPIDGains(0.1732, 3.062, 0.001108, fltd_hz=40.0)
    rate = math.radians(20.0)
    acro = acro_step(plant, ACPID(gains), acro_axis(FLOWN, "roll"), rate, 0.6)
    flown = step_from_record(acro["t"], acro["y"], acro["ref"])
    t, y, _ = simulate_step(plant, ACPID(gains), rate, 0.7)
    alone = step_from_record(t, y, np.full(t.size, rate))
    assert flown["overshoot_pct"] > alone["overshoot_pct"] + 3.0, (flown, alone)
    # the rate loop alone (ACRO_OPTIONS rate loop only, no acceleration limit) is the step
    only = acro_axis({**FLOWN, "ACRO_OPTIONS": 2.0, "ATC_ACCEL_R_MAX": 0.0}, "roll")
    bare = acro_step(plant, ACPID(gains), only, rate, 0.6)
    same = step_from_record(bare["t"], bare["y"], bare["ref"])
    assert abs(same["overshoot_pct"] - alone["overshoot_pct"]) < 1.0, (same, alone)
