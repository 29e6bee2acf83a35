"""Cascade attitude control: P on the angle, PD (or PID) on the rate, (4.6)–(4.10).

Roll and pitch: the outer loop turns the angle error into a desired rate (4.6)/(4.8), the
inner loop turns the rate error into the virtual control Up/Uq (4.7)/(4.9). Yaw has only
the inner loop: the pilot commands the yaw rate (4.10). Inputs and outputs are limited as
§4.3 describes: commanded angle (ANGLE_MAX), desired rate (ATC_RATE_MAX, ATC_YRATE_MAX)
and virtual control (ATC_OUT_MAX). Gains default to Table 4.1.

Units: the rate loops take their error in rad/s and give the virtual control in percent of
the rotor range [−100, 100]; so ATC_RAT_*_P is in %/(rad/s), _I in %/rad, _D in %·s/rad.

Changes in flight: the whole declared range is accepted on the ground, but while armed a
rate or angle gain (ATC_RAT_*_P, _I, _D, ATC_ANG_*_P) may move by at most a factor of
:data:`MAX_GAIN_STEP` per change (:func:`gain_step_refusal`): one PARAM_SET of P 1000 or
D 0 from the defaults flipped the vehicle.
"""

from __future__ import annotations

from collections.abc import Mapping

from numba import njit

from sitl.flight.pid import PID_SIZE, pid_update
from sitl.flight.rate_gains import (
    AXES,
    KEYS,
    RG_D,
    RG_I,
    RG_IMAX,
    RG_MU,
    RG_P,
    RG_SPP,
    RG_SPW,
    param_name,
)
from sitl.params import Param, declare

#: While armed a gain may change at most by this factor (up or down) per change.
MAX_GAIN_STEP = 2.0
_ARMED_RULE = "; armed: ×½…×2 per change"


def _rate_params(axis: str, p: float, d: float) -> tuple[Param, ...]:
    """The seven gains of :mod:`sitl.flight.rate_gains`, declared in its slot order."""
    name = {"RLL": "roll", "PIT": "pitch", "YAW": "yaw"}[axis]
    key = {k: param_name(axis, k) for k in KEYS}
    return (
        Param(key["P"], p, 0.0, 1000.0, "%/(rad/s)", f"{name} rate P gain K_P (4.5){_ARMED_RULE}"),
        Param(
            key["I"],
            0.0,
            0.0,
            1000.0,
            "%/rad",
            f"{name} rate I gain K_I (4.3){_ARMED_RULE}, or to 0, or from 0 up to the P gain",
        ),
        Param(key["D"], d, 0.0, 1000.0, "%·s/rad", f"{name} rate D gain K_D (4.5){_ARMED_RULE}"),
        Param(
            key["MU"],
            0.001,
            0.0,
            1.0,
            "rad/%",
            f"{name} derivative filter coefficient µ of (4.2): filter time constant K_D·µ seconds",
        ),
        Param(key["IMAX"], 20.0, 0.0, 100.0, "%", f"{name} integrator limit"),
        Param(
            key["SPW"],
            1.0,
            0.0,
            1.0,
            "",
            f"{name} set-point weight of the "
            "derivative: 1 differentiates the error as §4.3 did, 0 only the measurement (§7.2)",
        ),
        Param(
            key["SPP"],
            1.0,
            0.0,
            1.0,
            "",
            f"{name} set-point weight of the proportional term: P acts on SPP·target − rate "
            "(1 on the error as §4.3 did); below 1 a rate step overshoots less, the poles "
            "and the disturbance rejection unchanged",
        ),
    )


PARAMS = declare(
    Param(
        "ATC_ANG_RLL_P",
        4.0,
        0.0,
        50.0,
        "1/s",
        f"roll angle P gain P_φ (4.6), Table 4.1{_ARMED_RULE}",
    ),
    Param(
        "ATC_ANG_PIT_P",
        4.0,
        0.0,
        50.0,
        "1/s",
        f"pitch angle P gain P_θ (4.8), Table 4.1{_ARMED_RULE}",
    ),
    Param("ANGLE_MAX", 25.0, 5.0, 80.0, "deg", "roll and pitch command limit (Table 4.1)"),
    Param(
        "ATC_RATE_MAX", 100.0, 10.0, 720.0, "deg/s", "roll and pitch desired-rate limit (Table 4.1)"
    ),
    Param("ATC_YRATE_MAX", 100.0, 10.0, 720.0, "deg/s", "yaw rate command limit (Table 4.1)"),
    Param(
        "ATC_OUT_MAX",
        100.0,
        1.0,
        100.0,
        "%",
        "limit of the virtual controls Up, Uq, Ur "
        "(100 = the rotor range; at 50 the Table 4.1 rate loops fall into a saturated "
        "limit cycle under the thesis's 15° chirps)",
    ),
    *_rate_params("RLL", 10.0, 20.0),
    *_rate_params("PIT", 10.0, 20.0),
    *_rate_params("YAW", 60.0, 120.0),
)

#: The gains whose changes are limited while armed.
STEP_LIMITED = frozenset(
    ["ATC_ANG_RLL_P", "ATC_ANG_PIT_P"] + [param_name(a, k) for a in AXES for k in ("P", "I", "D")]
)


def gain_step_refusal(
    name: str, new: float, current: Mapping[str, float], default: float
) -> str | None:
    """Why an in-flight change of gain ``name`` to ``new`` is too large a step, or None.

    The new value must lie within a factor :data:`MAX_GAIN_STEP` of the current one.
    Exceptions, both harmless to the loop: an I gain may be set to 0, and raised from 0
    up to its axis's P gain. Another gain at 0 may be raised up to its default.
    """
    old = float(current[name])
    if new == old:
        return None
    is_i = name.startswith("ATC_RAT_") and name.endswith("_I")
    if old > 0.0:
        lo, hi = old / MAX_GAIN_STEP, old * MAX_GAIN_STEP
        if lo <= new <= hi or (is_i and new == 0.0):
            return None
        return (
            f"{name}: {new:g} refused while armed, more than ×{MAX_GAIN_STEP:g} from {old:g} "
            f"(allowed {lo:g}…{hi:g}; change it in steps, or disarmed)"
        )
    hi = float(current[name[:-1] + "P"]) if is_i else float(default)
    if new <= hi:
        return None
    what = "the P gain" if is_i else "its default"
    return f"{name}: {new:g} refused while armed, from 0 at most {hi:g} ({what}; or disarmed)"


# Memory of the three rate PIDs in the controller state block.
RATE_MEM_SIZE = 3 * PID_SIZE


@njit(cache=True)
def angle_to_rate(angle_cmd: float, angle: float, kp: float, rate_max: float) -> float:
    """(4.6)/(4.8): desired rate from the angle error, limited to ±rate_max."""
    r = kp * (angle_cmd - angle)
    if r > rate_max:
        return rate_max
    if r < -rate_max:
        return -rate_max
    return r


@njit(cache=True)
def rate_loop(mem, off, axis_gains, rate_des, rate_meas, ts, out_max, extra, scale):
    """(4.7)/(4.9)/(4.10) for one axis; ``axis_gains`` in the layout of
    :mod:`sitl.flight.rate_gains`, K_P, K_I and K_D times ``scale`` (the gain schedule of
    :mod:`sitl.flight.schedule`; 1 without it) with the derivative filter's time constant
    K_D·µ kept."""
    return pid_update(
        mem,
        off,
        rate_des,
        rate_meas,
        axis_gains[RG_P] * scale,
        axis_gains[RG_I] * scale,
        axis_gains[RG_D] * scale,
        axis_gains[RG_MU] / scale,
        axis_gains[RG_SPW],
        axis_gains[RG_SPP],
        axis_gains[RG_IMAX],
        out_max,
        ts,
        extra,
    )
