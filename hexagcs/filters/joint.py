"""Gyro filters and rate gains designed together, from one flight's gyro and its models.

The identified plant of each axis goes from the rate controller's output to the rate the
controller measures: the gyro after the vehicle's current filters. Other gyro filters make
another plant, G·F_new/F_old, whose extra phase lag at the crossover is phase margin lost.
:func:`design` therefore

1. takes the harmonic notch of :func:`hexagcs.filters.analysis.recommend` (every chosen
   harmonic :data:`~hexagcs.filters.analysis.HARMONIC_TARGET_DB` down at every throttle
   flown, with the least lag at the crossover) and candidate gyro low-passes that take
   every peak no notch covers :data:`~hexagcs.filters.analysis.RESONANCE_TARGET_DB` down;
2. screens each candidate (a gyro low-pass for all axes, a D-term low-pass per axis where
   the autopilot has one) with the gains designed on the current filters: the exact phase
   margin as flown with the filter change in the loop (:func:`margins_with`), and the
   D-term noise the pre-filter gyro would give (:func:`dterm_noise`);
3. trades the D term's noise with the gains designed again (:func:`trade`,
   :mod:`hexagcs.filters.dtrade`), else keeps the screening's choice (within
   :data:`PM_BUDGET_DEG` and :data:`NOISE_SLACK`), and designs the gains again on the plant
   with the chosen filters' lag (:func:`redesign`: the change of lag at the crossover as a
   change of the plant's delay, so that the pole placement, the margins and the flown step
   all see it), reporting the exact margins of the result with the filters in the loop.

Everything here is pure: gyro batches, models and parameters in; filters, gains, margins
and each peak's attenuation out (:class:`JointDesign`). See docs/filters.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hexagcs.filters import analysis, digital, dtrade
from hexagcs.filters.filterset import FilterSet, phase_lag_deg
from hexagcs.filters.logdata import GyroBatch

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
#: The first share of each batch is left out of the D-term noise (the filters' start).
SETTLE_SHARE = 0.25
#: The D-term noise is the D term's RMS above this frequency (Hz; at most a quarter of the
#: loop rate): below it is the vehicle's own motion, which the D term is there to damp.
NOISE_FROM_HZ = 20.0
AXES = ("roll", "pitch", "yaw")
#: Fewer hover batches than this say too little of the noise to design filters from.
MIN_HOVER_BATCHES = 4


@dataclass(frozen=True)
class NoiseStudy:
    """What one flight's gyro says, as :func:`hexagcs.filters.report.analyse` found it.

    Attributes
    ----------
    study : ThrottleStudy
        Spectra, peaks and motor harmonics per throttle bin.
    current : FilterSet
        The vehicle's filters (of one axis; the gyro filters are every axis's).
    pre : list of dict
        Per bin and peak: frequency, kind, pre-filter level (:func:`analysis.pre_levels`).
    floor_db, hover : float
        The hover spectrum's floor and the hover throttle.
    measured_pre : bool
        The log had pre-filter gyro (else levels are estimates).
    design_notch : bool
        The gyro was logged at the filters' rate, so a notch may be designed from it.
    hover_batches : list of GyroBatch
        The hover's batches (pre-filter where the log has them).
    throttles : list of ndarray
        The logged throttle at each sample of each hover batch.
    dropped : str
        What the logger's dropped messages did to the gyro and what to set instead (the
        filter model's warning; empty when it dropped none that mattered).
    """

    study: Any
    current: FilterSet
    pre: list[dict]
    floor_db: float
    hover: float
    measured_pre: bool
    design_notch: bool
    hover_batches: list[GyroBatch] = field(repr=False)
    throttles: list[np.ndarray] = field(repr=False)
    dropped: str = ""
    quiet: list[int] | None = field(default=None, repr=False)
    post_quiet: list[GyroBatch] = field(default_factory=list, repr=False)

    @classmethod
    def from_analysis(cls, work: Mapping[str, Any],
                      windows: Sequence[tuple[float, float]] = ()) -> NoiseStudy:  # fmt: skip
        """From the ``work`` of :func:`hexagcs.filters.report.analyse`; ``windows``: the
        (start, end) times (s) of the flight's manoeuvres, whose motion the D-term noise
        leaves out (:func:`clear_of`)."""
        g = work["g"]
        batches = list(work["hover_batches"])
        kept = clear_of(batches, windows)
        post = g.post()
        return cls(
            study=work["study"], current=work["current"], pre=list(work["pre"]),
            floor_db=float(work["floor_db"]), hover=float(work["hover"]),
            measured_pre=bool(work["measured_pre"]), design_notch=bool(work["design_notch"]),
            hover_batches=batches, throttles=[analysis.batch_throttle(g, b) for b in batches],
            dropped=g.model.dropped_warning(g.dropped, g.source) if g.dropped else "",
            quiet=[i for i, b in enumerate(batches) if any(b is k for k in kept)],
            post_quiet=clear_of(hover_post(g, float(work["hover"]), post), windows),
        )  # fmt: skip

    @property
    def noise_batches(self) -> list[tuple[GyroBatch, np.ndarray]]:
        """The hover batches the D-term noise is predicted from, with their throttles:
        those clear of the manoeuvres (all where none was said)."""
        idx = range(len(self.hover_batches)) if self.quiet is None else self.quiet
        return [(self.hover_batches[i], self.throttles[i]) for i in idx]


#: A batch this long (s) after a manoeuvre's end still shows it (the vehicle settling).
SETTLE_AFTER_S = 1.0


def clear_of(batches: list, windows: Sequence[tuple[float, float]]) -> list:
    """The batches that overlap no window (nor the :data:`SETTLE_AFTER_S` after one); all of
    them where fewer than two would be left."""
    kept = [
        b
        for b in batches
        if not any(b.t0 < end + SETTLE_AFTER_S and b.t1 > start for start, end in windows)
    ]
    return kept if len(kept) >= 2 else batches


def hover_post(g: Any, hover: float, post: list | None = None) -> list:
    """The log's post-filter batches at the hover throttle (within a fifth of it; all
    where none is or the throttle is not logged)."""
    post = g.post() if post is None else post
    if not post or g.throttle is None:
        return post
    thr = np.array([g.throttle_of(b) for b in post])
    return [b for b, t in zip(post, thr, strict=True) if abs(t - hover) <= 0.2 * hover] or post


@dataclass
class AxisInput:
    """One axis as designed on the current filters.

    ``model``: the identified model (``hexagcs.ident.model.Model``) the gains were designed
    on; ``tune``: that design (:class:`hexagcs.tune.design.AxisTune`, with its controller);
    ``how``: what :func:`hexagcs.tune.pipeline.tune_from_models` took besides (autopilot,
    settings, overshoot_max).
    """

    model: Any
    tune: Any
    how: dict[str, Any] = field(default_factory=dict)
    #: The vehicle's current KD and the controller it flies with its current gains (None:
    #: not known; the trade of the D term's noise then has no reference).
    current_kd: float | None = None
    current_controller: Any = None


@dataclass
class JointDesign:
    """The filters and gains designed together (see the module docstring).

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


# -- the filters in the loop ---------------------------------------------------------------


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


def _with_fltd(tune: Any, axis: str, fltd_hz: float | None) -> Any:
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


# -- the D-term noise ----------------------------------------------------------------------


def filtered_hover(noise: NoiseStudy, fset: FilterSet) -> list[np.ndarray]:
    """The hover batches clear of the manoeuvres (:attr:`NoiseStudy.noise_batches`)
    through ``fset``'s gyro filters (n x 3 each)."""
    return [analysis.filter_batch(fset, b, thr).xyz for b, thr in noise.noise_batches]


def measured_dterm(noise: NoiseStudy, fset: FilterSet, kd: float, axis: str) -> float | None:
    """The D term's noise the vehicle's filters ``fset`` and ``kd`` gave in the hover: that
    of the logged post-filter gyro clear of the manoeuvres (None without one)."""
    post = noise.post_quiet
    if not post:
        return None
    fs = float(np.median([b.fs for b in post]))
    return dterm_noise([b.xyz for b in post], fs, fset.with_rates(fs), kd, axis)


def dterm_noise(filtered: Sequence[np.ndarray], fs: float, fset: FilterSet, kd: float,
                axis: str, weight: Callable[[np.ndarray], np.ndarray] | None = None,
                ) -> float | None:  # fmt: skip
    """RMS of the rate PID's D term in hover (the output's unit: ArduPilot's PIDR.D) from
    gyro batches already through the gyro filters: read at the loop rate (the loop takes
    the latest sample), the D path's filters (error filter, D-term low-pass), the
    derivative over a loop period, times KD. ``weight``: the gain (of the frequency in Hz)
    other gains would put on the gyro the batches were flown with
    (:func:`sensitivity_change`); None keeps the flown one. None without batches."""
    series = dterm_series(filtered, fs, fset, kd, axis)
    if not series:
        return None
    if weight is not None:
        series = reshaped(series, fset.loop_rate_hz, weight)
    return dterm_rms(series, fset.loop_rate_hz)


def dterm_series(filtered: Sequence[np.ndarray], fs: float, fset: FilterSet, kd: float,
                 axis: str) -> list[np.ndarray]:  # fmt: skip
    """The D term (at the loop rate) of each gyro batch already through the gyro filters:
    what :func:`dterm_noise` takes the RMS of."""
    col = AXES.index(axis)
    fl = fset.loop_rate_hz
    out = []
    for xyz in filtered:
        y = xyz[:, col]
        if fset.model.dterm_at_gyro_rate:
            y, _ = digital.apply(fset.dterm_gyro_sections(), y)
        y = y[loop_ticks(y.size, fs, fl)]
        e, _ = digital.apply(fset.loop_sections("d"), -y)
        out.append(kd * np.diff(e) * fl)
    return out


def loop_ticks(n: int, fs: float, loop_hz: float) -> np.ndarray:
    """Indices of the latest of ``n`` gyro samples at ``fs`` at each tick of a loop at
    ``loop_hz``: what the loop reads. Not every ``round(fs/loop_hz)``-th sample: a 1 kHz
    gyro under ArduCopter's 400 Hz loop is 2.5 samples a tick, and rounding 2.5 took every
    second or every third sample as the log's rate came out a hair under or over 1 kHz,
    a derivative at 500 or 333 Hz read as one at 400 Hz (65 % apart on one flight)."""
    if fs <= loop_hz:
        return np.arange(n)
    ticks = np.arange(int(np.floor((n - 1) * loop_hz / fs)) + 1)
    return np.minimum(np.floor(ticks * fs / loop_hz + 1e-9).astype(int), n - 1)


def reshaped(series: Sequence[np.ndarray], rate_hz: float,
             weight: Callable[[np.ndarray], np.ndarray]) -> list[np.ndarray]:  # fmt: skip
    """Each series with its spectrum's magnitude times ``weight`` (of the frequency in Hz),
    its phase kept: the series a loop of another sensitivity would have shown. The mean and
    the linear trend are taken out first (the FFT's wrap-around would make an edge of them)."""
    out = []
    for d in series:
        d = np.asarray(d, dtype=float)
        if d.size < 4:
            out.append(d)
            continue
        n = np.arange(d.size)
        d = d - np.polyval(np.polyfit(n, d, 1), n)
        f = np.fft.rfftfreq(d.size, 1.0 / rate_hz)
        out.append(np.fft.irfft(np.fft.rfft(d) * weight(f), n=d.size))
    return out


def sensitivity_change(plant: Any, new: Any, old: Any,
                       ratio_of: Callable[[np.ndarray], np.ndarray] | None = None,
                       ) -> Callable[[np.ndarray], np.ndarray]:  # fmt: skip
    """|S_new / S_old| as a function of the frequency (Hz): how much the gyro in hover
    changes when the controller ``old`` it was flown with becomes ``new`` (and the gyro
    filters change by ``ratio_of(ω)``, :func:`gyro_change`).

    The gyro in a closed loop is the sensitivity S = 1/(1 + L) times what disturbs it (the
    sensor's noise, the motors' and the air's torques), L the loop as flown (the
    controller, its hold and the identified ``plant``, :func:`flown_loop_response`): on
    ArduCopter's SITL the D term's noise in hover is mostly the loop's own motion near
    its resonance (17-24 Hz, 10-20 dB over the gyro's floor, moving with the gains), not
    the sensor's noise. Above the loop's Nyquist frequency, and where L is not finite, the
    change is 1."""
    from hexagcs.tune.controllers.base import flown_loop_response

    def weight(f_hz: np.ndarray) -> np.ndarray:
        om = 2.0 * math.pi * np.maximum(np.asarray(f_hz, dtype=float), 1e-3)
        out = np.ones(om.size)
        on, ln = flown_loop_response(plant, new, om)
        oo, lo = flown_loop_response(plant, old, om)
        k = min(on.size, oo.size)
        if ratio_of is not None and k:
            ln = ln[:k] * ratio_of(on[:k])
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.abs((1.0 + lo[:k]) / (1.0 + ln[:k]))
        out[:k] = np.where(np.isfinite(w), w, 1.0)
        return out

    return weight


def dterm_rms(series: Sequence[np.ndarray], rate_hz: float) -> float | None:
    """The D-term noise of D-term series sampled at the loop rate (predicted, or logged as
    PIDR/PIDP/PIDY.D): RMS above :data:`NOISE_FROM_HZ` (a second-order Butterworth
    high-pass; a quarter of the loop rate where that is lower), each series' first
    :data:`SETTLE_SHARE` left out. None without samples."""
    from scipy import signal

    fc = min(NOISE_FROM_HZ, 0.25 * rate_hz)
    sos = signal.butter(2, fc, "highpass", fs=rate_hz, output="sos")
    kept = []
    for d in series:
        d = np.asarray(d, dtype=float)
        if d.size < 16:
            continue
        h = signal.sosfilt(sos, d - d[0])
        kept.append(h[int(SETTLE_SHARE * h.size) :])
    if not kept:
        return None
    both = np.concatenate(kept)
    return float(np.sqrt(np.mean(both**2))) if both.size else None


# -- peaks ---------------------------------------------------------------------------------


def peak_rows(noise: NoiseStudy, fset: FilterSet) -> list[dict[str, Any]]:
    """Each peak's attenuation by the current and by ``fset``'s filters (dB, positive: down),
    on the gyro (what P and I see) and on the D path, and whether it meets its target."""
    rows = []
    for r in noise.pre:
        b = analysis._bin_of(noise.study, r["throttle"])
        thr = b.throttles or (b.throttle,)
        d_gain = [abs(fset.response(np.array([r["f_hz"]]), t, "d")[0]) ** 2 for t in thr]
        d_db = float(10 * np.log10(max(np.mean(d_gain), 1e-30)))
        att = -analysis.bin_gain_db(fset, r["f_hz"], b)
        harmonic = r["kind"].startswith("motor harmonic")
        target = (analysis.HARMONIC_TARGET_DB if harmonic
                  else analysis.RESONANCE_TARGET_DB if r["kind"] == "fixed resonance" else None)  # fmt: skip
        rows.append({
            "f_hz": r["f_hz"], "throttle": r["throttle"], "kind": r["kind"],
            "pre_db": r["pre_db"], "pre_is_estimate": r["pre_is_estimate"],
            "current_attenuation_db": -r["current_gain_db"], "attenuation_db": att,
            "d_path_attenuation_db": -d_db, "post_db": r["pre_db"] - att,
            "target_db": target, "met": None if target is None else bool(att >= target),
        })  # fmt: skip
    return rows


def _attenuation_ok(rows: Sequence[dict]) -> bool:
    return all(r["met"] is not False for r in rows)


def _worst_shortfall(rows: Sequence[dict]) -> float:
    gaps = [r["target_db"] - r["attenuation_db"] for r in rows if r["target_db"] is not None]
    return max(gaps, default=0.0)


# -- candidates ----------------------------------------------------------------------------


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
    ok = [c for c in cands if _attenuation_ok(peak_rows(noise, replace(notched, gyro_lpf_hz=c)))]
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


# -- the design ----------------------------------------------------------------------------


def shifted(axis: str, model: Any, delay_s: float) -> tuple[Any, list[str]]:
    """``model`` with its delay changed by ``delay_s`` (the filters' lag at the crossover),
    and a note where that would make it negative (then none: conservative)."""
    from hexagcs.continuous import ContinuousModel

    notes = []
    c = model.continuous
    new_delay = float(c.delay) + delay_s
    if new_delay < 0:
        notes.append(f"{axis}: the filters remove {-delay_s * 1e3:.1f} ms of lag, more than the "
                     f"model's delay ({c.delay * 1e3:.1f} ms): designed with none (conservative)")  # fmt: skip
        new_delay = 0.0
    return replace(model, continuous=ContinuousModel(c.num, c.den, new_delay)), notes


def redesign(axis: str, model: Any, delay_s: float, how: Mapping[str, Any], loop: Any,
             fltd_hz: float | None, lam: complex | None = None,
             m: float | None = None, kp_step: float | None = None,
             ) -> tuple[Any, list[str]]:  # fmt: skip
    """The gains designed again on ``model`` with its delay changed by ``delay_s`` (the
    filters' lag) and the D-term low-pass held at ``fltd_hz`` (None: as the loop model
    chooses), at the pole pair ``lam`` with dominance ``m`` where given (the trade's
    choice). Returns the AxisTune (checked against that plant) and notes."""
    from hexagcs.tune.pipeline import DEFAULT_M, tune_from_models

    m2, notes = shifted(axis, model, delay_s)
    settings = dict(how.get("settings") or {})
    if fltd_hz is not None:
        settings["fltd_hz"] = fltd_hz
        settings["fltd_fixed"] = 1.0
    if kp_step is not None:
        settings["kp_step"] = kp_step
    tu, _ = tune_from_models(
        axis, [m2], m2, loop, autopilot=how.get("autopilot"), settings=settings,
        overshoot_max=how.get("overshoot_max", math.inf), lam=lam,
        m=DEFAULT_M if m is None else m,
    )  # fmt: skip
    return tu, notes


def design(noise: NoiseStudy, axes: Mapping[str, AxisInput], loop: Any,
           params: Mapping[str, float], redesign_gains: bool = True) -> JointDesign:  # fmt: skip
    """Filters and gains together (see the module docstring).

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
    from hexagcs.continuous import as_continuous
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
    candidates, table = [], []
    for lpf in lpf_candidates(noise, notched, rec.gyro_lpf_hz):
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
                ctl = _with_fltd(a.tune, ax, fd)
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
        ok = _attenuation_ok(rows)
        score = sum(_rel_noise(p["pick"]["dterm_noise"], cur_noise.get(ax))
                    for ax, p in per_axis.items())  # fmt: skip
        worst_loss = max((p["pick"]["pm_loss_deg"] for p in per_axis.values()), default=0.0)
        candidates.append((trial, rows, per_axis, ok, fits, score, worst_loss, filt))
        table.append({"gyro_lpf_hz": lpf, "attenuation_met": ok, "within_budget": fits,
                      "worst_shortfall_db": _worst_shortfall(rows), "worst_pm_loss_deg": worst_loss,
                      "relative_dterm_noise": score,
                      "axes": {ax: p["options"] for ax, p in per_axis.items()}})  # fmt: skip
    # the quietest that meets the targets within the budget; else the one within the budget
    # closest to the targets; else the one losing least
    good = [c for c in candidates if c[3] and c[4]]
    if good:
        chosen = _quiet_least_loss(good, lambda c: c[5], lambda c: c[6])
        why = (f"of those taking every peak to its target within {PM_BUDGET_DEG:g}° of phase "
               f"margin, and with a D term within {NOISE_SLACK:g}x of the quietest's, the one "
               "losing least margin")  # fmt: skip
    elif fitting := [c for c in candidates if c[4]]:
        chosen = min(fitting, key=lambda c: (_worst_shortfall(c[1]), c[5]))
        why = f"no low-pass within {PM_BUDGET_DEG:g}° of phase margin took every peak to its "
        why += "target: the one closest to it"
    else:
        chosen = min(candidates, key=lambda c: c[6])
        why = f"every low-pass cost more than {PM_BUDGET_DEG:g}° of phase margin: the least"
    refs = {ax: reference(noise, a, own[ax], base, fs, loop) for ax, a in tuned.items()}
    picks: dict[str, Any] = {}
    trade_why: dict[str, str] = {}
    if redesign_gains:
        lpf, picks, trade_why, traded = trade(noise, tuned, own, refs, candidates, w_c, loop, fs)
        for t in table:
            t["trade"] = traded.get(t["gyro_lpf_hz"])
        if lpf is not None:
            chosen = next(c for c in candidates if c[0].gyro_lpf_hz == lpf)
            why = ("of those taking every peak to its target, the one whose axes have the most "
                   f"designs with a D term within {dtrade.NOISE_TARGET:g}x of the current gains' "
                   f"that keep {dtrade.PM_FLOOR_DEG:g}° of phase margin and the rise")  # fmt: skip
    trial, rows, per_axis, *_, chosen_filt = chosen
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
        plant = as_continuous(a.tune.plant)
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
        ratio = lambda om, t=trial: gyro_change(cur, t, om, hover)  # noqa: E731
        ctl = tu.controller if tu is not a.tune else _with_fltd(tu, ax, fd)
        m = margins_with(tu, plant, ratio, ctl)
        # the original model with the filters' exact response is the truth the redesign
        # (on the delay-shifted plant) is judged against
        tu.margins["flown_pm_deg"] = m["pm_deg"]
        tu.margins["flown_gm_db"] = m["gm_db"]
        lag_fb = phase_lag_deg(fset_ax, m["crossover_hz"], hover, "feedback")
        lag_d = phase_lag_deg(fset_ax, m["crossover_hz"], hover, "d")
        lag_cur = phase_lag_deg(own[ax], m["crossover_hz"], hover, "feedback")
        w = (sensitivity_change(plant, ctl, a.current_controller, ratio)
             if ctl is not None and a.current_controller is not None else None)  # fmt: skip
        dn = dterm_noise(chosen_filt, fs, fset_ax, tu.kd, ax, w)
        ref = refs[ax]
        axes_out[ax] = {
            "tune": tu, "dterm_lpf_hz": fd,
            "margins": {**m, "pm_before_redesign_deg": per_axis[ax]["pick"]["pm_deg"],
                        "pm_current_filters_deg": per_axis[ax]["pm_base_deg"]},
            "filter_lag_deg": {"feedback": lag_fb, "d": lag_d, "current_feedback": lag_cur},
            "delay_change_s": dtau,
            "rise": {"flown_s": tu.flown.get("rise_s"), "kept_s": ref.rise_s,
                     "kept_of": ref.rise_of, "current_gains_s": ref.gains_rise_s,
                     "limit_s": ref.rise_limit_s},
            "dterm_noise": {"current": ref.predicted, "current_measured": ref.measured,
                            "current_kd": ref.kd, "target": ref.noise_target, "chosen": dn,
                            "ratio": dn / ref.noise if dn is not None and ref.noise else None,
                            "first_design": cur_noise.get(ax),
                            "traded": pick is not None, "why": trade_why.get(ax, ""),
                            "batches": {"pre_filter": len(noise.noise_batches),
                                        "post_filter": len(noise.post_quiet)},
                            "unit": "rate controller output (PIDR/PIDP/PIDY.D)",
                            "predicted_from": "pre-filter gyro" if noise.measured_pre
                            else "post-filter gyro (the current filters' noise removed is not seen)"},
        }  # fmt: skip
    changes = filter_changes(params, out_params, trial, per_axis, why, f_ref)
    for c in changes:
        if trial.model.param_role(c["name"]) == "dterm":
            ax = next((x for x in AXES if f"_{_code(x)}_" in c["name"]), "")
            if ax in axes_out and axes_out[ax]["dterm_noise"]["traded"]:
                c["reason"] = (
                    f"D-term low-pass with the gains: {axes_out[ax]['dterm_noise']['why']}"
                )
    lines = report_lines(trial, rows, axes_out, changes)
    return JointDesign(trial, out_params, changes, axes_out, rows, table, lines + notes)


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
    from hexagcs.continuous import as_continuous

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
          refs: Mapping[str, dtrade.Reference], candidates: Sequence[tuple], w_c: Mapping[str, float],
          loop: Any, fs: float) -> tuple[float | None, dict, dict, dict]:  # fmt: skip
    """The D term's noise traded (:mod:`hexagcs.filters.dtrade`) over the gyro low-passes
    that take every peak to its target (:func:`hexagcs.filters.dtrade.rank_lpf`: the
    one with traded designs on the most axes, the quietest of those). Returns the low-pass chosen (None: no trade; the screening's choice
    stands), the traded design per axis (None where there is none), why per axis, and per
    low-pass tried what each axis's trade found."""
    from hexagcs.continuous import as_continuous

    per_lpf: dict[float, dict[str, Any]] = {}
    whys: dict[float, dict[str, str]] = {}
    traded: dict[float, dict[str, Any]] = {}
    if not noise.measured_pre:
        why = "the log has no pre-filter gyro: the D term's noise of other filters is not known"
        return None, {}, {ax: why for ax in tuned}, {}
    # the low-passes that take every peak to its target, or all where none does (the
    # screening then chose the one closest to the targets)
    pool = [c for c in candidates if c[3]] or list(candidates)
    for trial, _rows, per_axis, _ok, *_, filt in pool:
        lpf = trial.gyro_lpf_hz
        per_lpf[lpf], whys[lpf], traded[lpf] = {}, {}, {}
        for ax, a in tuned.items():
            fltds = [o["dterm_lpf_hz"] for o in per_axis[ax]["options"]]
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


def on_axis(trial: FilterSet, own: FilterSet, fd: float | None) -> FilterSet:
    """``trial``'s gyro filters (every axis's) with the loop-rate filters of the axis whose
    current filters are ``own``: its error filter (ArduCopter's yaw ``FLTE`` 2.5 Hz, which
    the design keeps) and the D-term low-pass ``fd`` (None: its own)."""
    return replace(trial, axis=own.axis, error_lpf_hz=own.error_lpf_hz,
                   dterm_lpf_hz=fd if fd is not None else own.dterm_lpf_hz)  # fmt: skip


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


def filter_changes(params: Mapping[str, float], new: Mapping[str, float], fset: FilterSet,
                   per_axis: Mapping[str, Any], why: str, f_ref: float) -> list[dict[str, Any]]:  # fmt: skip
    """Each filter parameter that changes, with its reason."""
    out = []
    for name, value in new.items():
        old = params.get(name)
        if old is not None and math.isclose(float(old), float(value), rel_tol=1e-6, abs_tol=1e-6):
            continue
        role = fset.model.param_role(name)
        if role == "notch":
            reason = ("the harmonic notch on the motor harmonics: every chosen harmonic "
                      f"{analysis.HARMONIC_TARGET_DB:g} dB down at every throttle flown (or the "
                      f"deepest), least lag at {f_ref:.1f} Hz")  # fmt: skip
        elif role == "gyro":
            reason = f"gyro low-pass: {why}"
        elif role == "dterm":
            ax = next((a for a in AXES if f"_{_code(a)}_" in name), "")
            pick = per_axis.get(ax, {}).get("pick", {})
            reason = (f"D-term low-pass: within {NOISE_SLACK:g}x of the quietest D term and "
                      f"{PM_BUDGET_DEG:g}° of phase margin, the one losing least "
                      f"({pick.get('pm_loss_deg', math.nan):.1f}° before the gains were designed "
                      "again)")  # fmt: skip
        elif role == "error":
            reason = "error filter: as the analysis keeps it"
        else:
            reason = "set with the filters"
        out.append({"name": name, "old": old, "new": float(value), "reason": reason})
    return out


def _code(axis: str) -> str:
    from hexagcs.autopilots.base import AXIS_CODES

    return AXIS_CODES[axis]


def _ordinal(kind: str) -> str:
    if kind.startswith("motor harmonic"):
        n = int(kind.split()[-1])
        return {1: "fundamental", 2: "2nd harmonic", 3: "3rd harmonic"}.get(n, f"{n}th harmonic")
    return kind


def report_lines(fset: FilterSet, rows: Sequence[dict], axes: Mapping[str, dict],
                 changes: Sequence[dict]) -> list[str]:  # fmt: skip
    """One line per filter and axis: what each filter does to the peaks, and the margin."""
    lines = []
    worst = {}
    for r in rows:
        if r["target_db"] is None:
            continue
        k = _ordinal(r["kind"])
        if k not in worst or r["attenuation_db"] < worst[k]["attenuation_db"]:
            worst[k] = r
    peaks = ", ".join(f"{k} {r['f_hz']:.0f} Hz −{r['attenuation_db']:.0f} dB"
                      for k, r in sorted(worst.items(), key=lambda kv: kv[1]["f_hz"]))  # fmt: skip
    notch = fset.notches[0] if fset.notches else None
    if notch is not None:
        lines.append(f"harmonic notch {notch.freq_hz:.1f} Hz, bandwidth {notch.bandwidth_hz:.1f} Hz, "
                     f"{notch.attenuation_db:g} dB, harmonics mask {notch.harmonics}"
                     + (f", reference throttle {notch.ref:.3f}" if notch.ref else ", fixed"))  # fmt: skip
    lines.append(
        f"gyro low-pass {fset.gyro_lpf_hz:g} Hz: {peaks or 'no peaks'} (worst over the throttle flown)"
    )
    for ax, a in axes.items():
        m = a["margins"]
        lag = a["filter_lag_deg"]
        cost = lag["feedback"] - lag["current_feedback"]
        d = a["dterm_lpf_hz"]
        dn = a["dterm_noise"]
        noise = ""
        if dn["chosen"] is not None:
            noise = f", D-term noise {dn['chosen']:.2g} predicted"
            was = [f"{dn[k]:.2g} {w}" for k, w in (("current_measured", "measured"),
                   ("current", "predicted")) if dn.get(k) is not None]  # fmt: skip
            if was:
                noise += f" (the current gains' {', '.join(was)} in the hover"
                noise += f": {dn['ratio']:.2f}x)" if dn.get("ratio") is not None else ")"
            noise += (
                "" if dn.get("traded") else f"; not traded: {dn['why']}" if dn.get("why") else ""
            )
        head = f"{ax}: " + (f"D-term low-pass {d:g} Hz, " if d is not None else "")
        lines.append(
            f"{head}phase margin {m['pm_deg']:.0f}° at {m['crossover_hz']:.1f} Hz "
            f"({-cost:+.0f}° from the filter change; the filters' lag there {lag['feedback']:.0f}° "
            f"on P and I, {lag['d']:.0f}° on D){noise}"
        )
    for c in changes:
        old = "unset" if c["old"] is None else f"{c['old']:g}"
        lines.append(f"{c['name']} {old} → {c['new']:g}: {c['reason']}")
    return lines
