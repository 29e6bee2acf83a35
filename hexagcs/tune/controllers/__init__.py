"""Discrete rate-controller models, one module per autopilot, behind one interface.

:class:`~hexagcs.tune.controllers.base.RateController` is what design and checks use:
step it (:func:`~hexagcs.tune.controllers.base.simulate_step`), read its discrete
frequency response (margins of the loop as flown), map it to the autopilot's parameters.

=============  =====================================  ================================
autopilot      module                                 controller
=============  =====================================  ================================
``hexa-sitl``  :mod:`~.hexasitl`                      the vehicle's PID (4.3)–(4.5)
``arducopter`` :mod:`~.ardupilot`                     AC_PID (``ATC_RAT_*``)
``px4``        :mod:`~.px4`                           RateControl (``MC_*RATE_*``)
=============  =====================================  ================================
"""

from __future__ import annotations

from collections.abc import Mapping

from hexagcs.errors import UsageError
from hexagcs.tune.controllers import ardupilot, px4
from hexagcs.tune.controllers.base import (
    RateController,
    flown_loop_response,
    replay,
    simulate_step,
)
from hexagcs.tune.controllers.hexasitl import HexaSitlPID
from hexagcs.tune.gains import DEFAULT_TF, DEFAULTS, default_gain
from hexagcs.tune.plant import Plant

AUTOPILOTS = ("hexa-sitl", "arducopter", "px4")

# Loop rate and output limit each autopilot flies by default (hexa-sitl: the vehicle's
# declarations; ArduCopter: SCHED_LOOP_RATE; PX4: IMU_GYRO_RATEMAX).
DEFAULT_RATE_HZ = {
    "hexa-sitl": DEFAULTS["SCHED_LOOP_HZ"],
    "arducopter": ardupilot.LOOP_RATE_HZ,
    "px4": px4.LOOP_RATE_HZ,
}
DEFAULT_OUT_MAX = {
    "hexa-sitl": DEFAULTS["ATC_OUT_MAX"],
    "arducopter": ardupilot.OUT_MAX,
    "px4": px4.OUT_MAX,
}


def check_autopilot(autopilot: str) -> str:
    """The autopilot's name, refused with the choices when unknown."""
    if autopilot not in AUTOPILOTS:
        raise UsageError(f"unknown autopilot {autopilot!r} ({', '.join(AUTOPILOTS)})")
    return autopilot


def controller_for(
    autopilot: str,
    kp: float,
    ki: float,
    kd: float,
    axis: str,
    *,
    rate_hz: float | None = None,
    out_max: float | None = None,
    imax: float | None = None,
    ff: float = 0.0,
    tf: float = DEFAULT_TF,
    spw: float = 1.0,
    fltt_hz: float | None = None,
    flte_hz: float | None = None,
    fltd_hz: float | None = None,
    dgyro_cutoff_hz: float = 30.0,
) -> RateController:
    """The discrete controller ``autopilot`` flies for the continuous gains KP, KI, KD.

    Options that do not exist on an autopilot are ignored there: ``tf`` and ``spw`` are
    hexa-sitl's (derivative filter time constant, set-point weight), ``fltt_hz``,
    ``flte_hz`` and ``fltd_hz`` ArduPilot's filters (None: ArduCopter's defaults for the
    axis), ``dgyro_cutoff_hz`` PX4's D-term filter. ``imax`` is the integrator limit in the
    output's unit (hexa-sitl %, ArduPilot IMAX, PX4 MC_*R_INT_LIM); ``ff`` the
    feed-forward gain on the target (ArduPilot, PX4).
    """
    check_autopilot(autopilot)
    rate = DEFAULT_RATE_HZ[autopilot] if rate_hz is None else float(rate_hz)
    limit = DEFAULT_OUT_MAX[autopilot] if out_max is None else float(out_max)
    if autopilot == "hexa-sitl":
        if imax is None:
            imax = default_gain(axis, "IMAX")
        return HexaSitlPID(kp, ki, kd, tf=tf, spw=spw, imax=imax, out_max=limit, rate_hz=rate)
    if autopilot == "arducopter":
        gains = ardupilot.from_design(
            kp, ki, kd, axis, ff=ff, imax=imax, fltt_hz=fltt_hz, flte_hz=flte_hz, fltd_hz=fltd_hz
        )
        return ardupilot.ACPID(gains, rate_hz=rate, out_max=limit)
    gains = px4.from_design(
        kp, ki, kd, ff=ff, int_lim=0.3 if imax is None else imax, dgyro_cutoff_hz=dgyro_cutoff_hz
    )
    return px4.PX4RateControl(gains, rate_hz=rate, out_max=limit)


def design_plant(autopilot: str, plant: Plant, axis: str, flte_hz: float | None = None) -> Plant:
    """The plant the continuous design should see behind ``autopilot``'s controller.

    ArduPilot filters the error before P, I and D (``FLTE``, 2.5 Hz on yaw by default), so
    the design places its poles for the plant with that filter in series; the others see
    the identified plant.
    """
    check_autopilot(autopilot)
    if autopilot != "arducopter":
        return plant
    flte = ardupilot.from_design(0.0, 0.0, 0.0, axis, flte_hz=flte_hz).flte_hz
    return ardupilot.error_filtered_plant(plant, flte)


def settings_choices(
    autopilot: str, settings: Mapping[str, float], rate_hz: float, axis: str
) -> list[dict[str, float]]:
    """The controller settings a design may fly on ``autopilot``, the vehicle's own first:
    on ArduCopter the derivative filter (:func:`~.ardupilot.derivative_filter_choices`),
    elsewhere the settings as they are."""
    check_autopilot(autopilot)
    settings = dict(settings)
    if autopilot != "arducopter":
        return [settings]
    choices = ardupilot.derivative_filter_choices(settings.get("fltd_hz"), rate_hz, axis)
    return [{**settings, "fltd_hz": f} for f in choices]


def target_shaping(autopilot: str, axis: str, plant: Plant) -> tuple[dict[str, float], list[str]]:
    """The parameters that shape ``autopilot``'s rate targets for ``plant`` and notes on
    how they were chosen: ArduCopter's acceleration limit (``ATC_ACCEL_x_MAX``,
    :func:`~.ardupilot.accel_limit_params`); nothing for hexa-sitl and PX4, whose rate
    loops take the target as it comes."""
    check_autopilot(autopilot)
    if autopilot != "arducopter":
        return {}, []
    return ardupilot.accel_limit_params(axis, plant)


__all__ = [
    "AUTOPILOTS",
    "DEFAULT_OUT_MAX",
    "DEFAULT_RATE_HZ",
    "HexaSitlPID",
    "RateController",
    "check_autopilot",
    "controller_for",
    "design_plant",
    "flown_loop_response",
    "replay",
    "settings_choices",
    "simulate_step",
    "target_shaping",
]
