"""Every autopilot's rate-loop model, by key: what ``hexagcs tune --autopilot`` and the
tuning pipeline look a controller up by.

=================  =============================================  ==============================
autopilot          module                                         controller
=================  =============================================  ==============================
``hexa-sitl``      :mod:`hexagcs.autopilots.hexa_sitl.controller`  the vehicle's PID (4.3)–(4.5)
``arducopter``     :mod:`hexagcs.autopilots.arducopter.controller` AC_PID (``ATC_RAT_*``)
``px4``            :mod:`hexagcs.autopilots.px4.controller`        RateControl (``MC_*RATE_*``)
=================  =============================================  ==============================

A model is found by its profile key (``"hexa_sitl"``) or by the name the command line
gives it (``"hexa-sitl"``); the functions below take either and hand the work to the
model (:class:`hexagcs.autopilots.base.LoopModel`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hexagcs.autopilots.arducopter.controller import ArduCopterLoop
from hexagcs.autopilots.base import LoopModel
from hexagcs.autopilots.hexa_sitl.controller import HexaSitlLoop
from hexagcs.autopilots.px4.controller import Px4Loop
from hexagcs.errors import UsageError
from hexagcs.tune.controllers.base import RateController
from hexagcs.tune.plant import Plant

#: The models, in the order the command line lists them.
LOOP_MODELS: tuple[LoopModel, ...] = (HexaSitlLoop(), ArduCopterLoop(), Px4Loop())
#: The names ``hexagcs tune --autopilot`` takes.
AUTOPILOTS = tuple(m.cli_name for m in LOOP_MODELS)
_BY_NAME = {n: m for m in LOOP_MODELS for n in (m.key, m.cli_name)}
#: Loop rate and output limit each autopilot flies by default, by command-line name.
DEFAULT_RATE_HZ = {m.cli_name: m.rate_hz for m in LOOP_MODELS}
DEFAULT_OUT_MAX = {m.cli_name: m.out_max for m in LOOP_MODELS}


def loop_model(autopilot: str) -> LoopModel:
    """The model of ``autopilot``'s rate loop (its key or command-line name), refused with
    the choices when unknown."""
    try:
        return _BY_NAME[autopilot]
    except KeyError:
        raise UsageError(f"unknown autopilot {autopilot!r} ({', '.join(AUTOPILOTS)})") from None


def check_autopilot(autopilot: str) -> str:
    """The autopilot's name, refused with the choices when unknown."""
    loop_model(autopilot)
    return autopilot


def controller_for(
    autopilot: str, kp: float, ki: float, kd: float, axis: str, **options: Any
) -> RateController:
    """The discrete controller ``autopilot`` flies for the continuous gains KP, KI, KD.

    Options that do not exist on an autopilot are ignored there: ``tf`` and ``spw`` are
    hexa-sitl's (derivative filter time constant, set-point weight), ``fltt_hz``,
    ``flte_hz`` and ``fltd_hz`` ArduPilot's filters (None: ArduCopter's defaults for the
    axis), ``dgyro_cutoff_hz`` PX4's D-term filter. ``rate_hz`` and ``out_max`` default to
    the autopilot's; ``imax`` is the integrator limit in the output's unit (hexa-sitl %,
    ArduPilot IMAX, PX4 MC_*R_INT_LIM); ``ff`` the feed-forward gain on the target
    (ArduPilot, PX4).
    """
    return loop_model(autopilot).controller(kp, ki, kd, axis, **options)


def loop_controller(loop: Any, kp: float, ki: float, kd: float) -> RateController:
    """The controller that flies KP, KI, KD on ``loop`` (:class:`hexagcs.tune.checks.OnboardLoop`)
    where no controller with the vehicle's own settings was built: the default controller
    of the loop's autopilot (``loop.autopilot``, :meth:`LoopModel.loop_controller`)."""
    return loop_model(loop.autopilot).loop_controller(kp, ki, kd, loop)


def design_plant(autopilot: str, plant: Plant, axis: str, flte_hz: float | None = None) -> Plant:
    """The plant the continuous design should see behind ``autopilot``'s controller
    (:meth:`LoopModel.design_plant`)."""
    return loop_model(autopilot).design_plant(plant, axis, flte_hz)


def settings_choices(
    autopilot: str, settings: Mapping[str, float], rate_hz: float, axis: str
) -> list[dict[str, float]]:
    """The controller settings a design may fly on ``autopilot``, the vehicle's own first
    (:meth:`LoopModel.settings_choices`)."""
    return loop_model(autopilot).settings_choices(settings, rate_hz, axis)


def target_shaping(autopilot: str, axis: str, plant: Plant) -> tuple[dict[str, float], list[str]]:
    """The parameters that shape ``autopilot``'s rate targets for ``plant`` and notes on
    how they were chosen (:meth:`LoopModel.target_shaping`)."""
    return loop_model(autopilot).target_shaping(axis, plant)


__all__ = [
    "AUTOPILOTS",
    "DEFAULT_OUT_MAX",
    "DEFAULT_RATE_HZ",
    "LOOP_MODELS",
    "check_autopilot",
    "controller_for",
    "design_plant",
    "loop_controller",
    "loop_model",
    "settings_choices",
    "target_shaping",
]
