"""Gain schedule of the rate loops over throttle and battery voltage (the thesis's §7.2).

The rate plant's gain, from the virtual control to the angular acceleration, is the slope
of the rotors' thrust at the PWM they run at. It moves with the hover throttle (payload,
tilt, climb) and with the battery: on hexa-sitl 2.3 times from 25 % to 75 % throttle on a
full battery, above the motors' pole where the loop crosses over, since the ESC curve (3.37) flattens with PWM. A loop tuned at one operating
point therefore crosses over slower at another, or with less phase margin. The schedule
scales the rate PIDs' P, I and D by the inverse of the plant gain's change,

    k = g(a_ref, V_ref) / g(a, V),   g(a, V) = V^n · (1 + c1·d + c2·d²),   d = a − a_ref

with ``a`` the collective throttle the vehicle commands now (0..1 of the PWM range) and V
its battery voltage: a thrust curve of third order in the throttle (its slope of second
order, as the slope of (3.37) is) scaled by the battery to the power n (1: thrust in
proportion to the motor voltage, which the ESC makes the battery's share). At the point
the gains were tuned at (``ATC_GS_THR_REF``, ``ATC_GS_V_REF``) the factor is 1, so the
schedule changes nothing there. The derivative filter's time constant K_D·µ is kept (µ is
divided by k). ``hexagcs envelope`` fits c1, c2 and n from the plant identified at several
operating points. The excitation added at the controller output is not scaled: the
schedule moves the controller, not the experiment.

Changes in flight: like a rate gain's (:mod:`sitl.flight.attitude`), a change of an
``ATC_GS_*`` parameter while armed may move the factor at the throttle flown by at most
×2 (:func:`schedule_step_refusal`): switching on a schedule fitted elsewhere could
otherwise multiply every rate gain by up to ``ATC_GS_MAX`` in one step.
"""

from __future__ import annotations

from collections.abc import Mapping

from numba import njit

from sitl.params import Param, declare

PARAMS = declare(
    Param(
        "ATC_GS_ENABLE",
        0,
        0,
        1,
        "",
        "gain schedule of the rate loops over throttle and battery (§7.2)",
        integer=True,
        values={0: "off", 1: "on"},
    ),
    Param(
        "ATC_GS_THR_REF",
        0.544,
        0.05,
        0.95,
        "",
        "throttle (0..1 of the PWM range) the rate gains were tuned at: the factor is 1 there",
    ),
    Param("ATC_GS_V_REF", 12.6, 5.0, 30.0, "V", "battery voltage the rate gains were tuned at"),
    Param(
        "ATC_GS_C1",
        0.0,
        -20.0,
        20.0,
        "",
        "plant gain's change per unit throttle from the reference, c1 of g = V^n(1 + c1·d + c2·d²)",
    ),
    Param(
        "ATC_GS_C2",
        0.0,
        -50.0,
        50.0,
        "",
        "plant gain's curvature in the throttle, c2 of g = V^n(1 + c1·d + c2·d²)",
    ),
    Param(
        "ATC_GS_VEXP",
        1.0,
        0.0,
        3.0,
        "",
        "exponent n of the battery voltage in the plant gain (1: gain in proportion to it)",
    ),
    Param(
        "ATC_GS_MAX",
        2.5,
        1.0,
        4.0,
        "",
        "limit of the schedule's factor, up (×MAX) and down (×1/MAX)",
    ),
)


@njit(cache=True)
def schedule_factor(
    a: float,
    v_ratio: float,
    a_ref: float,
    c1: float,
    c2: float,
    vexp: float,
    k_max: float,
) -> float:
    """k = g(a_ref, V_ref)/g(a, V) of the module doc, limited to [1/k_max, k_max].

    ``v_ratio`` is V/V_ref.
    """
    d = a - a_ref
    g = (1.0 + c1 * d + c2 * d * d) * v_ratio**vexp
    if g <= 1.0 / k_max:
        return k_max
    k = 1.0 / g
    if k > k_max:
        return k_max
    if k < 1.0 / k_max:
        return 1.0 / k_max
    return k


#: The parameters of the schedule (their changes in flight are limited).
SCHEDULE_PARAMS = frozenset(p.name for p in PARAMS)
#: While armed, a change may move the factor at most by this (up or down).
MAX_FACTOR_STEP = 2.0


def factor_of(p: Mapping[str, float], throttle: float) -> float:
    """The factor the schedule of parameters ``p`` gives at ``throttle`` (1 when it is off)."""
    if not p["ATC_GS_ENABLE"]:
        return 1.0
    return schedule_factor(
        throttle,
        p["SIM_BATT_V"] / p["ATC_GS_V_REF"],
        p["ATC_GS_THR_REF"],
        p["ATC_GS_C1"],
        p["ATC_GS_C2"],
        p["ATC_GS_VEXP"],
        p["ATC_GS_MAX"],
    )


def schedule_step_refusal(
    name: str, value: float, current: Mapping[str, float], candidate: Mapping[str, float],
    throttle: float,
) -> str | None:  # fmt: skip
    """Why setting ``name`` to ``value`` in flight moves the rate gains too far, or None.

    ``current`` and ``candidate`` are the parameters before and after, ``throttle`` the
    collective the vehicle flies (0..1 of the PWM range).
    """
    ratio = factor_of(candidate, throttle) / factor_of(current, throttle)
    if 1.0 / MAX_FACTOR_STEP <= ratio <= MAX_FACTOR_STEP:
        return None
    return (
        f"{name}: {value:g} refused while armed, it moves the rate gains ×{ratio:.2f} at this "
        f"throttle (at most ×{MAX_FACTOR_STEP:g} per change; change it in steps, or disarmed)"
    )
