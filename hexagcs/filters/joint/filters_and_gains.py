"""The joint design's entry: :func:`design` (see :mod:`hexagcs.filters.joint`) and what it
gives (:class:`JointDesign`). Everything here is pure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hexagcs.continuous import as_continuous
from hexagcs.filters import analysis
from hexagcs.filters.dterm import trade as dtrade
from hexagcs.filters.dterm.noise import dterm_noise
from hexagcs.filters.dterm.sensitivity import sensitivity_change
from hexagcs.filters.filterset import FilterSet, phase_lag_deg
from hexagcs.filters.joint import screening
from hexagcs.filters.joint.filter_change import (
    delay_change,
    gyro_change,
    margins_with,
    on_axis,
    with_fltd,
)
from hexagcs.filters.joint.lowpass_trade import reference, trade
from hexagcs.filters.joint.redesign import redesign
from hexagcs.filters.joint.study import AxisInput, NoiseStudy, filtered_hover
from hexagcs.filters.joint.summary import axis_of_param, filter_changes, report_lines

#: Fewer hover batches than this say too little of the noise to design filters from.
MIN_HOVER_BATCHES = 4


@dataclass
class JointDesign:
    """The filters and gains designed together (see :mod:`hexagcs.filters.joint`).

    Attributes
    ----------
    filters : FilterSet
        The gyro filters (notch, low-pass) chosen, with the first axis's D-term low-pass.
    params : dict
        Every filter parameter to set, all axes.
    changes : list of dict
        Each filter parameter that changes: ``name``, ``old``, ``new``, ``reason``.
    axes : dict
        Per axis: ``tune`` (the AxisTune redesigned), ``dterm_lpf_hz``, ``margins`` (exact,
        with the filters in the loop: ``pm_deg``, ``gm_db``, ``crossover_hz``,
        ``pm_before_redesign_deg``), ``filter_lag_deg`` (feedback and D paths at the
        crossover), ``delay_change_s``, ``dterm_noise`` (current and chosen, predicted),
        ``lines``.
    peaks : list of dict
        Each peak: frequency, throttle, kind, pre-filter level, its attenuation by the current
        and the chosen gyro filters and on the D path, and whether it meets its target.
    candidates : list of dict
        Every candidate screened, with its margins, D-term noise and verdict.
    lines : list of str
        The report, one line per filter and axis.
    """

    filters: FilterSet
    params: dict[str, float]
    changes: list[dict[str, Any]]
    axes: dict[str, dict[str, Any]]
    peaks: list[dict[str, Any]]
    candidates: list[dict[str, Any]]
    lines: list[str]

    def as_dict(self) -> dict[str, Any]:
        """The JSON summary (gains per axis as their AxisTune summary)."""
        axes = {}
        for ax, a in self.axes.items():
            axes[ax] = {k: v for k, v in a.items() if k != "tune"}
            axes[ax]["gains"] = dict(a["tune"].params) if a.get("tune") is not None else {}
        return {"params": self.params, "changes": self.changes, "axes": axes,
                "peaks": self.peaks, "candidates": self.candidates, "lines": self.lines}  # fmt: skip


def design(noise: NoiseStudy, axes: Mapping[str, AxisInput], loop: Any,
           params: Mapping[str, float], redesign_gains: bool = True) -> JointDesign:  # fmt: skip
    """Filters and gains together (see :mod:`hexagcs.filters.joint`).

    Parameters
    ----------
    noise
        The identification flight's gyro (:class:`NoiseStudy`).
    axes
        Per axis, its model and its design on the current filters (:class:`AxisInput`).
    loop
        The rate loop (:class:`hexagcs.tune.checks.OnboardLoop`).
    params
        The vehicle's parameters (for the per-axis filters they hold).
    redesign_gains
        False keeps the screened gains (no second design; for a quick look).
    """
    from hexagcs.errors import HexaError

    if len(noise.hover_batches) < MIN_HOVER_BATCHES:
        raise HexaError(
            f"{len(noise.hover_batches)} batch(es) of fast gyro in the hover, fewer than "
            f"{MIN_HOVER_BATCHES}: too little to design filters from ("
            + (
                noise.dropped
                or "a logger that drops records under load cuts a continuous gyro into "
                "pieces too short: log the batch sampler, or fly slower than real time"
            )
            + ")"
        )
    cur = noise.current
    model = cur.model
    hover = noise.hover
    tuned = {ax: a for ax, a in axes.items() if a.tune is not None and a.tune.params}
    w_c = {ax: a.tune.check.flown_margins.w_gain_cross for ax, a in tuned.items()}
    f_ref = float(np.nanmin(list(w_c.values()))) / (2 * math.pi) if w_c else 10.0
    if not math.isfinite(f_ref) or f_ref <= 0:
        f_ref = 10.0
    rec = analysis.recommend(noise.study, cur, hover, f_ref, noise.pre, noise.floor_db,
                             noise.measured_pre, noise.design_notch)["filters"]  # fmt: skip
    notched = rec  # its notch (and its low-pass, one of the candidates)
    base = filtered_hover(noise, replace(cur, axis="roll"))
    fs = float(np.median([b.fs for b in noise.hover_batches])) if noise.hover_batches else 0.0
    cur_noise, own = {}, {}
    for ax, a in tuned.items():
        own[ax] = replace(model.from_params(params, cur.gyro_rate_hz, ax),
                          gyro_lpf_order=cur.gyro_lpf_order)  # fmt: skip
        cur_noise[ax] = dterm_noise(base, fs, own[ax], a.tune.kd, ax)
    candidates, table = screening.screen(noise, tuned, notched, own, cur_noise, fs)
    chosen, why = screening.choose(candidates)
    refs = {ax: reference(noise, a, own[ax], base, fs, loop) for ax, a in tuned.items()}
    picks: dict[str, Any] = {}
    trade_why: dict[str, str] = {}
    if redesign_gains:
        lpf, picks, trade_why, traded = trade(noise, tuned, own, refs, candidates, w_c, loop, fs)
        for t in table:
            t["trade"] = traded.get(t["gyro_lpf_hz"])
        if lpf is not None:
            chosen = next(c for c in candidates if c.filters.gyro_lpf_hz == lpf)
            why = ("of those taking every peak to its target, the one whose axes have the most "
                   f"designs with a D term within {dtrade.NOISE_TARGET:g}x of the current gains' "
                   f"that keep {dtrade.PM_FLOOR_DEG:g}° of phase margin and the rise")  # fmt: skip
    trial, rows, per_axis = chosen.filters, chosen.rows, chosen.per_axis
    for t in table:
        t["chosen"] = t["gyro_lpf_hz"] == trial.gyro_lpf_hz
    out_params: dict[str, float] = {}
    axes_out: dict[str, dict[str, Any]] = {}
    notes: list[str] = []
    for ax, a in tuned.items():
        pick = picks.get(ax) if picks.get(ax) is not None else None
        fd = pick.dterm_lpf_hz if pick is not None else per_axis[ax]["pick"]["dterm_lpf_hz"]
        fset_ax = on_axis(trial, own[ax], fd)
        out_params.update(fset_ax.params())
        dtau = delay_change(cur, trial, w_c[ax], hover)
        if redesign_gains:
            lam, m_, k_ = (pick.lam, pick.m, pick.kp_step) if pick is not None else (None,) * 3
            tu, n = redesign(ax, a.model, dtau, a.how, loop, fd, lam, m_, k_)
            notes += n
            if not tu.params:
                notes.append(f"{ax}: no design with the new filters ({'; '.join(tu.warnings)}): "
                             "the screened gains kept")  # fmt: skip
                tu = a.tune
        else:
            tu = a.tune
        axes_out[ax] = _axis_result(noise, a, tu, ax, trial, own[ax], chosen, fd, fs, dtau,
                                    refs[ax], cur_noise.get(ax), pick is not None,
                                    trade_why.get(ax, ""))  # fmt: skip
    changes = filter_changes(params, out_params, trial, per_axis, why, f_ref)
    for c in changes:
        if trial.model.param_role(c["name"]) == "dterm":
            ax = axis_of_param(c["name"])
            if ax in axes_out and axes_out[ax]["dterm_noise"]["traded"]:
                c["reason"] = (
                    f"D-term low-pass with the gains: {axes_out[ax]['dterm_noise']['why']}"
                )
    lines = report_lines(trial, rows, axes_out, changes)
    return JointDesign(trial, out_params, changes, axes_out, rows, table, lines + notes)


def _axis_result(noise: NoiseStudy, a: AxisInput, tu: Any, ax: str, trial: FilterSet,
                 own: FilterSet, chosen: screening.Screened, fd: float | None, fs: float,
                 dtau: float, ref: dtrade.Reference, first_design: float | None, traded: bool,
                 why: str) -> dict[str, Any]:  # fmt: skip
    """One axis of the design with the chosen filters (``trial``'s, the D-term low-pass
    ``fd``): its gains ``tu`` with their exact margins with the filters in the loop
    (recorded on ``tu`` too), the filters' lag at the crossover, the rise against the one
    kept (``ref``), and the D term's noise predicted for its gains against the current
    ones' and the design on the current filters' (``first_design``)."""
    cur, hover = noise.current, noise.hover
    fset_ax = on_axis(trial, own, fd)
    plant = as_continuous(a.tune.plant)
    ratio = lambda om, t=trial: gyro_change(cur, t, om, hover)  # noqa: E731
    ctl = tu.controller if tu is not a.tune else with_fltd(tu, ax, fd)
    m = margins_with(tu, plant, ratio, ctl)
    # the original model with the filters' exact response is the truth the redesign
    # (on the delay-shifted plant) is judged against
    tu.margins["flown_pm_deg"] = m["pm_deg"]
    tu.margins["flown_gm_db"] = m["gm_db"]
    lag_fb = phase_lag_deg(fset_ax, m["crossover_hz"], hover, "feedback")
    lag_d = phase_lag_deg(fset_ax, m["crossover_hz"], hover, "d")
    lag_cur = phase_lag_deg(own, m["crossover_hz"], hover, "feedback")
    w = (sensitivity_change(plant, ctl, a.current_controller, ratio)
         if ctl is not None and a.current_controller is not None else None)  # fmt: skip
    dn = dterm_noise(chosen.filtered, fs, fset_ax, tu.kd, ax, w)
    screened = chosen.per_axis[ax]
    return {
        "tune": tu, "dterm_lpf_hz": fd,
        "margins": {**m, "pm_before_redesign_deg": screened["pick"]["pm_deg"],
                    "pm_current_filters_deg": screened["pm_base_deg"]},
        "filter_lag_deg": {"feedback": lag_fb, "d": lag_d, "current_feedback": lag_cur},
        "delay_change_s": dtau,
        "rise": {"flown_s": tu.flown.get("rise_s"), "kept_s": ref.rise_s,
                 "kept_of": ref.rise_of, "current_gains_s": ref.gains_rise_s,
                 "limit_s": ref.rise_limit_s},
        "dterm_noise": {"current": ref.predicted, "current_measured": ref.measured,
                        "current_kd": ref.kd, "target": ref.noise_target, "chosen": dn,
                        "ratio": dn / ref.noise if dn is not None and ref.noise else None,
                        "first_design": first_design, "traded": traded, "why": why,
                        "batches": {"pre_filter": len(noise.noise_batches),
                                    "post_filter": len(noise.post_quiet)},
                        "unit": "rate controller output (PIDR/PIDP/PIDY.D)",
                        "predicted_from": "pre-filter gyro" if noise.measured_pre
                        else "post-filter gyro (the current filters' noise removed is not seen)"},
    }  # fmt: skip
