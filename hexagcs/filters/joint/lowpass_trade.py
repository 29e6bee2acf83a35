"""The D term's noise traded with the gains over the screened gyro low-passes.

Per low-pass that takes every peak to its target, each axis's designs
(:func:`hexagcs.filters.dterm.trade.axis_candidates`) are judged against the vehicle's
current gains and filters (:func:`reference`) and the quietest that keeps the margin and
the rise is picked (:func:`hexagcs.filters.dterm.trade.choose`); the low-pass kept is the
one whose axes have the most such picks, the quietest of those
(:func:`hexagcs.filters.dterm.trade.rank_lpf`). Everything here is pure.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from hexagcs.continuous import as_continuous
from hexagcs.filters.dterm import trade as dtrade
from hexagcs.filters.dterm.noise import dterm_noise, dterm_rms, dterm_series
from hexagcs.filters.dterm.sensitivity import reshaped, sensitivity_change
from hexagcs.filters.filterset import FilterSet
from hexagcs.filters.joint.filter_change import delay_change, gyro_change, on_axis
from hexagcs.filters.joint.redesign import shifted
from hexagcs.filters.joint.screening import Screened
from hexagcs.filters.joint.study import AxisInput, NoiseStudy, measured_dterm


def reference(noise: NoiseStudy, a: AxisInput, own: FilterSet, base: Sequence[np.ndarray],
              fs: float, loop: Any) -> dtrade.Reference:  # fmt: skip
    """The vehicle's current gains and filters on an axis: their D term's noise measured in
    the hover (the logged post-filter gyro) and predicted (the pre-filter gyro ``base``
    through ``own``), and the rise the trade keeps: that of the design on the current
    filters (what the tune would fly without designing the filters), the current gains'
    flown rise on the axis's identified model where that design's is not known.

    Not the current gains' where they rise faster: ArduCopter's defaults rise 7 % faster
    than the design on the SITL hexarotor's roll (17.4 against 18.6 ms) with a KD six
    times AutoTune's, five to nine times its D term's noise; held to their rise, the
    trade could only pick designs as noisy as AutoTune's gains, which rise in 19.6 ms."""
    kd = a.current_kd
    if kd is None:
        return dtrade.Reference(None, None, None, math.nan)
    predicted = dterm_noise(base, fs, own, kd, own.axis) if noise.measured_pre else None
    measured = measured_dterm(noise, own, kd, own.axis)
    rise = dtrade.current_rise(as_continuous(a.tune.plant), a.current_controller, loop)
    first = a.tune.flown.get("rise_s", math.nan)
    if math.isfinite(first):
        return dtrade.Reference(float(kd), measured, predicted, first,
                                "the design on the current filters", rise)  # fmt: skip
    return dtrade.Reference(float(kd), measured, predicted, rise, gains_rise_s=rise)


def trade(noise: NoiseStudy, tuned: Mapping[str, AxisInput], own: Mapping[str, FilterSet],
          refs: Mapping[str, dtrade.Reference], candidates: Sequence[Screened],
          w_c: Mapping[str, float], loop: Any, fs: float,
          ) -> tuple[float | None, dict, dict, dict]:  # fmt: skip
    """The D term's noise traded (:mod:`hexagcs.filters.dterm.trade`) over the gyro
    low-passes that take every peak to its target (:func:`~hexagcs.filters.dterm.trade.rank_lpf`:
    the one with traded designs on the most axes, the quietest of those). Returns the
    low-pass chosen (None: no trade; the screening's choice stands), the traded design per
    axis (None where there is none), why per axis, and per low-pass tried what each axis's
    trade found."""
    per_lpf: dict[float, dict[str, Any]] = {}
    whys: dict[float, dict[str, str]] = {}
    traded: dict[float, dict[str, Any]] = {}
    if not noise.measured_pre:
        why = "the log has no pre-filter gyro: the D term's noise of other filters is not known"
        return None, {}, {ax: why for ax in tuned}, {}
    # the low-passes that take every peak to its target, or all where none does (the
    # screening then chose the one closest to the targets)
    pool = [c for c in candidates if c.attenuation_met] or list(candidates)
    for c in pool:
        trial, filt = c.filters, c.filtered
        lpf = trial.gyro_lpf_hz
        per_lpf[lpf], whys[lpf], traded[lpf] = {}, {}, {}
        for ax, a in tuned.items():
            fltds = [o["dterm_lpf_hz"] for o in c.per_axis[ax]["options"]]
            if trial.model.dterm_filter and fltds and fltds[0] not in (None, 0.0):
                top = 0.25 * trial.loop_rate_hz
                fltds = sorted({*fltds, *(f for f in dtrade.LOW_FLTD_HZ if f <= top)})
            plant = as_continuous(a.tune.plant)
            m2, _ = shifted(ax, a.model, delay_change(noise.current, trial, w_c[ax], noise.hover))
            ratio = lambda om, t=trial: gyro_change(noise.current, t, om, noise.hover)  # noqa: E731
            per_kd = {
                fd: _unit_noise(filt, fs, on_axis(trial, own[ax], fd), ax, plant, ratio,
                                a.current_controller)
                for fd in fltds
            }  # fmt: skip
            cands = dtrade.axis_candidates(ax, plant, m2.continuous, ratio, loop, a.how,
                                           a.tune.lam, per_kd)  # fmt: skip
            pick, why = dtrade.choose(cands.options, refs[ax], cands.fly,
                                      a.how.get("overshoot_max", math.inf))  # fmt: skip
            if pick is not None and not pick.rise_s <= refs[ax].rise_limit_s:
                # a quiet design that only comes near the fastest quiet one is not taken:
                # on ArduCopter's SITL a 10 Hz gyro low-pass's rose in 41 ms, twice the
                # design on the current filters
                why = f"none keeps the rise: {why}"
                pick = None
            per_lpf[lpf][ax], whys[lpf][ax] = pick, why
            traded[lpf][ax] = {"designs": len(cands.options), "why": why,
                               "pick": pick.as_dict() if pick is not None else None}  # fmt: skip
    if not any(p is not None for d in per_lpf.values() for p in d.values()):
        return None, {}, next(reversed(whys.values()), {}), traded
    lpf = dtrade.rank_lpf(per_lpf, refs)
    return lpf, per_lpf[lpf], whys[lpf], traded


def _unit_noise(
    filt: Sequence[np.ndarray],
    fs: float,
    fset: FilterSet,
    axis: str,
    plant: Any,
    ratio_of: Callable,
    current: Any,
) -> Callable[[Any], float | None]:
    """The D term's noise per unit of KD with the filters ``fset`` as a function of the
    controller that flies it: the hover gyro ``filt`` reshaped by the loop's change of
    sensitivity from the ``current`` controller's (as it was flown) to that one's; as
    flown where either is not known."""
    series = dterm_series(filt, fs, fset, 1.0, axis)
    fl = fset.loop_rate_hz

    def noise(ctl: Any) -> float | None:
        if not series:
            return None
        if ctl is None or current is None:
            return dterm_rms(series, fl)
        return dterm_rms(
            reshaped(series, fl, sensitivity_change(plant, ctl, current, ratio_of)), fl
        )

    return noise
