"""Other filters in the loop the gains were designed for.

The identified plant goes from the rate controller's output to the gyro *after* the current
filters, so other gyro filters make the plant G·F_new/F_old (:func:`gyro_change`), whose
lag at the crossover is phase margin lost (:func:`margins_with`) or a change of the plant's
delay (:func:`delay_change`). Everything here is pure.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from hexagcs.filters import digital
from hexagcs.filters.filterset import FilterSet


def gyro_change(old: FilterSet, new: FilterSet, omega: np.ndarray, throttle: float) -> np.ndarray:
    """F_new/F_old at ``omega`` (rad/s): the gyro-rate filters' change the identified plant
    (measured through the old ones) sees."""
    f = np.asarray(omega, dtype=float) / (2 * math.pi)
    h_old = digital.response(old.gyro_sections(throttle), f, old.gyro_rate_hz)
    h_new = digital.response(new.gyro_sections(throttle), f, new.gyro_rate_hz)
    return h_new / h_old


def delay_change(old: FilterSet, new: FilterSet, omega: float, throttle: float) -> float:
    """The change of lag at ``omega`` (rad/s) as a change of delay (s): what the plant's
    delay grows by (shrinks, negative) with the new filters around the crossover."""
    ratio = gyro_change(old, new, np.array([omega]), throttle)[0]
    return float(-np.angle(ratio) / omega)


def margins_with(tune: Any, plant: Any, ratio_of, controller: Any = None) -> dict[str, float]:
    """Exact margins of ``tune``'s loop as flown on ``plant`` with the filter change
    ``ratio_of(omega)`` in the loop (``controller``: another one than the tune's, e.g. with
    another D-term low-pass). Crossover in Hz."""
    from hexagcs.tune.controllers.base import flown_loop_response
    from hexagcs.tune.margins import frequency_grid, margins_from_response

    ctl = controller or tune.controller
    om, resp = flown_loop_response(plant, ctl, frequency_grid(tune.design))
    m = margins_from_response(resp * ratio_of(om), om)
    return {"pm_deg": m.pm_deg, "gm_db": m.gm_db, "crossover_hz": m.w_gain_cross / (2 * math.pi)}


def with_fltd(tune: Any, axis: str, fltd_hz: float | None) -> Any:
    """The tune's controller with another D-term low-pass (None: its own)."""
    from hexagcs.autopilots.loops import loop_model

    ctl = tune.controller
    if fltd_hz is None or ctl is None:
        return ctl
    settings = dict(tune.source.how.get("settings") or {}) if tune.source else {}
    settings["fltd_hz"] = fltd_hz
    return loop_model(ctl.autopilot).controller(
        tune.kp, tune.ki, tune.kd, axis, rate_hz=ctl.rate_hz, out_max=ctl.out_max, **settings
    )


def on_axis(trial: FilterSet, own: FilterSet, fd: float | None) -> FilterSet:
    """``trial``'s gyro filters (every axis's) with the loop-rate filters of the axis whose
    current filters are ``own``: its error filter (ArduCopter's yaw ``FLTE`` 2.5 Hz, which
    the design keeps) and the D-term low-pass ``fd`` (None: its own)."""
    return replace(trial, axis=own.axis, error_lpf_hz=own.error_lpf_hz,
                   dterm_lpf_hz=fd if fd is not None else own.dterm_lpf_hz)  # fmt: skip
