"""The filter candidates screened with the gains designed on the current filters.

Each gyro low-pass candidate (one for all axes, with the recommended notch) and, per axis
where the autopilot has one, each D-term low-pass candidate is judged by the exact phase
margin as flown with the filter change in the loop and by the D-term noise the hover's
gyro would give through it. Of the low-passes that take every peak to its target within
:data:`PM_BUDGET_DEG` on every axis, those whose D term is within :data:`NOISE_SLACK` of
the quietest's, the one losing least margin (:func:`choose`). Everything here is pure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from hexagcs.continuous import as_continuous
from hexagcs.filters.dterm.noise import dterm_noise
from hexagcs.filters.filterset import FilterSet
from hexagcs.filters.joint.filter_change import gyro_change, margins_with, on_axis, with_fltd
from hexagcs.filters.joint.peaks import attenuation_ok, peak_rows, worst_shortfall
from hexagcs.filters.joint.study import AxisInput, NoiseStudy, filtered_hover

#: Phase margin (degrees) a filter change may cost the current design at its crossover on
#: any axis; the gains are then designed again for what it costs.
PM_BUDGET_DEG = 5.0
#: Of the candidates within the budget, those whose D-term noise is within this factor of
#: the quietest's count as quiet; of them the one losing least margin is kept: a lower
#: low-pass that makes the D term only a little quieter costs the gains their speed.
NOISE_SLACK = 1.25
#: Gyro low-pass cutoffs tried (Hz), within what the analysis allows.
LPF_STEP_HZ = 10.0
#: One cutoff this far (Hz) below the lower of the recommendation and the current one is
#: screened too, not under :data:`LOW_LPF_MIN_HZ`: on ArduCopter's SITL hexarotor 15 Hz
#: instead of 20 Hz made the quietest designs at 20 ms of rise 1.3 times quieter, its lag
#: on P and I in every design's flown loop and step.
LOW_LPF_STEP_HZ = 5.0
LOW_LPF_MIN_HZ = 10.0
#: At most this many gyro low-pass candidates are screened.
MAX_LPF = 5


class Screened(NamedTuple):
    """One gyro low-pass candidate as screened: its filters (the notch and the low-pass),
    each peak's row (:func:`peak_rows`), per axis its D-term low-pass options and pick,
    whether every peak meets its target and every axis has an option within the budget,
    the picks' D term against the current design's summed over the axes, the worst margin
    lost, and the hover gyro through its filters."""

    filters: FilterSet
    rows: list[dict[str, Any]]
    per_axis: dict[str, dict[str, Any]]
    attenuation_met: bool
    within_budget: bool
    relative_noise: float
    worst_pm_loss_deg: float
    filtered: list[np.ndarray]


def lpf_candidates(noise: NoiseStudy, notched: FilterSet, recommended_hz: float) -> list[float]:
    """Gyro low-pass cutoffs to screen: the analysis's recommendation, the current one, and
    :data:`LPF_STEP_HZ` steps below the recommendation down to 15 Hz, one
    :data:`LOW_LPF_STEP_HZ` below the lower of the two, each taking the peaks to their
    targets with the notch (all kept when none does)."""
    cur = noise.current
    hi = recommended_hz
    grid = {round(recommended_hz, 1), round(cur.gyro_lpf_hz, 1)}
    f = recommended_hz - LPF_STEP_HZ
    while f >= 15.0 and len(grid) < 2 * MAX_LPF:
        grid.add(round(f, 1))
        f -= LPF_STEP_HZ
    low = min(recommended_hz, cur.gyro_lpf_hz) - LOW_LPF_STEP_HZ
    if low >= LOW_LPF_MIN_HZ:
        grid.add(round(low, 1))
    cands = sorted((c for c in grid if 0 < c <= max(hi, cur.gyro_lpf_hz)), reverse=True)
    ok = [c for c in cands if attenuation_ok(peak_rows(noise, replace(notched, gyro_lpf_hz=c)))]
    return (ok or cands)[:MAX_LPF]


def dterm_candidates(fset: FilterSet, axis_settings: Mapping[str, float], lpf_hz: float,
                     axis: str) -> list[float | None]:  # fmt: skip
    """D-term low-pass cutoffs to screen on an axis: None (the autopilot has none of its own,
    or its value stays), else half the gyro low-pass (ArduPilot's tuning rule), the
    vehicle's and the loop model's choices, at most a quarter of the loop rate."""
    if not fset.model.dterm_filter:
        return [None]
    top = 0.25 * fset.loop_rate_hz
    own = axis_settings.get("fltd_hz")
    if own is not None and own <= 0:
        return [0.0]  # a D-term filter switched off stays off
    vals = {round(lpf_hz / 2.0, 1), 20.0, 40.0}
    if own:
        vals.add(float(own))
    return sorted(v for v in vals if 0 < v <= top)


def screen(noise: NoiseStudy, tuned: Mapping[str, AxisInput], notched: FilterSet,
           own: Mapping[str, FilterSet], cur_noise: Mapping[str, float | None],
           fs: float) -> tuple[list[Screened], list[dict[str, Any]]]:  # fmt: skip
    """Every gyro low-pass candidate of :func:`lpf_candidates` with ``notched``'s notch,
    screened on each axis of ``tuned`` with its design on the current filters (``own``:
    each axis's current filters; ``cur_noise``: that design's D-term noise through them).
    Returns the candidates and their table for the report."""
    cur = noise.current
    hover = noise.hover
    candidates, table = [], []
    for lpf in lpf_candidates(noise, notched, notched.gyro_lpf_hz):
        trial = replace(notched, gyro_lpf_hz=lpf)
        rows = peak_rows(noise, trial)
        filt = filtered_hover(noise, trial)
        per_axis, fits = {}, True
        for ax, a in tuned.items():
            plant = as_continuous(a.tune.plant)
            base_m = margins_with(a.tune, plant, lambda om: 1.0)
            ratio = lambda om, t=trial: gyro_change(cur, t, om, hover)  # noqa: E731
            settings = dict(a.how.get("settings") or {})
            options = []
            for fd in dterm_candidates(trial, settings, lpf, ax):
                fset_ax = on_axis(trial, own[ax], fd)
                ctl = with_fltd(a.tune, ax, fd)
                m = margins_with(a.tune, plant, ratio, ctl)
                loss = base_m["pm_deg"] - m["pm_deg"]
                dn = dterm_noise(filt, fs, fset_ax, a.tune.kd, ax)
                options.append({"dterm_lpf_hz": fd, "pm_deg": m["pm_deg"], "pm_loss_deg": loss,
                                "dterm_noise": dn, "within_budget": loss <= PM_BUDGET_DEG})  # fmt: skip
            within = [o for o in options if o["within_budget"]]
            fits = fits and bool(within)
            pick = (_quiet_least_loss(within, lambda o: o["dterm_noise"], lambda o: o["pm_loss_deg"])
                    if within else min(options, key=lambda o: o["pm_loss_deg"]))  # fmt: skip
            per_axis[ax] = {"options": options, "pick": pick, "pm_base_deg": base_m["pm_deg"]}
        ok = attenuation_ok(rows)
        score = sum(_rel_noise(p["pick"]["dterm_noise"], cur_noise.get(ax))
                    for ax, p in per_axis.items())  # fmt: skip
        worst_loss = max((p["pick"]["pm_loss_deg"] for p in per_axis.values()), default=0.0)
        candidates.append(Screened(trial, rows, per_axis, ok, fits, score, worst_loss, filt))
        table.append({"gyro_lpf_hz": lpf, "attenuation_met": ok, "within_budget": fits,
                      "worst_shortfall_db": worst_shortfall(rows), "worst_pm_loss_deg": worst_loss,
                      "relative_dterm_noise": score,
                      "axes": {ax: p["options"] for ax, p in per_axis.items()}})  # fmt: skip
    return candidates, table


def choose(candidates: Sequence[Screened]) -> tuple[Screened, str]:
    """The screening's choice and why: the quietest that meets the targets within the
    budget (:data:`NOISE_SLACK`, then the least margin lost); else the one within the
    budget closest to the targets; else the one losing least."""
    good = [c for c in candidates if c.attenuation_met and c.within_budget]
    if good:
        chosen = _quiet_least_loss(good, lambda c: c.relative_noise, lambda c: c.worst_pm_loss_deg)
        why = (f"of those taking every peak to its target within {PM_BUDGET_DEG:g}° of phase "
               f"margin, and with a D term within {NOISE_SLACK:g}x of the quietest's, the one "
               "losing least margin")  # fmt: skip
    elif fitting := [c for c in candidates if c.within_budget]:
        chosen = min(fitting, key=lambda c: (worst_shortfall(c.rows), c.relative_noise))
        why = f"no low-pass within {PM_BUDGET_DEG:g}° of phase margin took every peak to its "
        why += "target: the one closest to it"
    else:
        chosen = min(candidates, key=lambda c: c.worst_pm_loss_deg)
        why = f"every low-pass cost more than {PM_BUDGET_DEG:g}° of phase margin: the least"
    return chosen, why


def _quiet_least_loss(items: Sequence, noise_of, loss_of):
    """Of ``items``, those whose noise is within :data:`NOISE_SLACK` of the least (all where
    the noise is not known), the one with the least margin loss."""
    known = [noise_of(x) for x in items if noise_of(x) is not None]
    if known:
        limit = NOISE_SLACK * min(known)
        items = [x for x in items if noise_of(x) is None or noise_of(x) <= limit + 1e-15]
    return min(items, key=loss_of)


def _rel_noise(n: float | None, ref: float | None) -> float:
    if n is None:
        return 0.0
    return n / ref if ref else n
