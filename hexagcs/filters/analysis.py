"""Re-filtering a log and recommending filters, from the gyro batches of one flight.

* :func:`refilter`: the pre-filter batches through a :class:`FilterSet` as the autopilot
  runs it (the same biquads at the batch's sample rate, the throttle notch following the
  logged throttle sample by sample) → the predicted post-filter batches.
* :func:`compare_at_peaks`: the predicted and the logged post-filter spectra at each peak.
* :func:`pre_levels`: each peak's pre-filter level: measured where the log has pre-filter
  batches, else the post-filter level less the current filters' gain there (an estimate,
  said so, and only as good as the post-filter peak stands above the noise).
* :func:`recommend`: the harmonic notch (throttle or fixed, whichever keeps the deeper
  worst-case attenuation of the harmonics over the throttle range flown), the gyro
  low-pass and the D-term low-pass, each peak's attenuation and the phase lag the filters
  add at the crossover (:func:`~hexagcs.filters.filterset.phase_lag_deg`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from hexagcs.filters import digital, spectra
from hexagcs.filters.filterset import FilterSet, HarmonicNotch, phase_lag_deg, phase_lags
from hexagcs.filters.logdata import GyroBatch, GyroLog

#: The attenuation each motor harmonic should get (dB below its pre-filter level).
HARMONIC_TARGET_DB = 30.0
#: The attenuation a fixed resonance should get from the low-pass and notches (dB).
RESONANCE_TARGET_DB = 20.0
#: The gyro low-pass is not lowered to more lag at the crossover than this (degrees), or
#: than the current one has where that is more.
LPF_LAG_DEG = 30.0
#: ArduPilot's harmonic notch takes at most three harmonics.
MAX_HARMONICS = 3


def batch_throttle(g: GyroLog, b: GyroBatch) -> np.ndarray:
    """The logged throttle at each sample of a batch (the notch's input)."""
    t = b.t0 + np.arange(len(b.xyz)) / b.fs
    if g.throttle is None:
        return np.zeros(t.size)
    return np.interp(t, *g.throttle)


def filter_batch(fset: FilterSet, b: GyroBatch, throttle: np.ndarray) -> GyroBatch:
    """One batch through the gyro-rate filters of ``fset`` (run at the batch's rate)."""
    fs = b.fs
    out = np.empty_like(b.xyz)
    lpf = [replace(fset, gyro_rate_hz=fs).gyro_lpf_section()]
    static = [digital.notch_px4(c, bw, fs) for c, bw in fset.static_notches]
    for ax in range(3):
        y, _ = digital.apply(lpf + static, b.xyz[:, ax])
        for n in fset.notches:
            y = digital.harmonic_notch_apply(
                y, fs, n.fundamental(throttle), n.bandwidth_hz, n.attenuation_db,
                n.harmonics, n.double, base_hz=n.freq_hz,
            )  # fmt: skip
        out[:, ax] = y
    return GyroBatch(b.t0, fs, out, True, b.sensor, b.lsb)


def as_logged(batches: Sequence[GyroBatch]) -> list[GyroBatch]:
    """Batches rounded to the resolution their log writes (``lsb``), as the logged
    post-filter gyro is: the batch sampler's integers put a floor under its spectrum
    (about -90 dB summed over the axes for ArduPilot's gyro) that filtered float samples
    lack, so a prediction to be checked against it is rounded the same way."""
    return [replace(b, xyz=np.round(b.xyz / b.lsb) * b.lsb) if b.lsb > 0 else b for b in batches]


def refilter(
    g: GyroLog, fset: FilterSet, batches: Sequence[GyroBatch] | None = None
) -> list[GyroBatch]:
    """The pre-filter batches (default: all of the log's) as ``fset`` would filter them."""
    return [
        filter_batch(fset, b, batch_throttle(g, b))
        for b in (g.pre() if batches is None else batches)
    ]


@dataclass(frozen=True)
class PeakCheck:
    """A peak's level in the predicted and the logged post-filter spectra (dB)."""

    f_hz: float
    predicted_db: float
    measured_db: float

    @property
    def difference_db(self) -> float:
        return self.predicted_db - self.measured_db


def compare_at_peaks(predicted: spectra.Spectrum, measured: spectra.Spectrum,
                     freqs: Sequence[float]) -> list[PeakCheck]:  # fmt: skip
    """Predicted against logged post-filter level at each frequency (summed axes)."""
    return [PeakCheck(float(f), predicted.level_db(f), measured.level_db(f)) for f in freqs]


def bin_gain_db(fset: FilterSet, f_hz: float, b: spectra.ThrottleBin) -> float:
    """The filters' power gain (dB) at ``f_hz`` averaged over a bin's batches, each with the
    notch where its throttle put it (the bin's spectrum is such an average)."""
    thr = b.throttles or (b.throttle,)
    power = [10 ** (fset.gyro_gain_db([f_hz], t)[0] / 10) for t in thr]
    return float(10 * np.log10(max(np.mean(power), 1e-30)))


def pre_levels(study: spectra.ThrottleStudy, fset: FilterSet, measured_pre: bool) -> list[dict]:
    """Per throttle bin and peak: frequency, logged level, the current filters' gain
    there (the notch placed for the bin's throttle) and the pre-filter level."""
    rows = []
    for b in study.bins:
        for p in b.peaks:
            gain = bin_gain_db(fset, p.f_hz, b)
            rows.append({
                "throttle": b.throttle, "f_hz": p.f_hz, "kind": p.kind, "logged_db": p.level_db,
                "current_gain_db": gain,
                "pre_db": p.level_db if measured_pre else p.level_db - gain,
                "pre_is_estimate": not measured_pre,
            })  # fmt: skip
    return rows


@dataclass(frozen=True)
class Harmonic:
    """A motor harmonic over the throttle range: order, (throttle, frequency) per bin."""

    order: int
    points: tuple[tuple[float, float], ...]


def harmonics_seen(study: spectra.ThrottleStudy) -> list[Harmonic]:
    """The motor harmonics found in the bins, with where each was at each throttle."""
    found: dict[int, list[tuple[float, float]]] = {}
    for b in study.bins:
        for p in b.peaks:
            if p.kind.startswith("motor harmonic"):
                found.setdefault(int(p.kind.split()[-1]), []).append((b.throttle, p.f_hz))
    return [Harmonic(n, tuple(found[n])) for n in sorted(found)]


def _bin_of(study: spectra.ThrottleStudy, throttle: float) -> spectra.ThrottleBin:
    return min(study.bins, key=lambda b: abs(b.throttle - throttle))


def _worst_notch_db(notch: HarmonicNotch, harmonics: Sequence[Harmonic], fs: float) -> float:
    """The least attenuation (dB, positive) a notch gives any harmonic at any throttle."""
    worst = np.inf
    for h in harmonics:
        for thr, f in h.points:
            gain = digital.gain_db(notch.sections(fs, thr), [f], fs)[0]
            worst = min(worst, -float(gain))
    return float(worst) if np.isfinite(worst) else 0.0


def notch_candidates(study: spectra.ThrottleStudy, hover: float, harmonics: int,
                     attenuation_db: float = 40.0) -> list[HarmonicNotch]:  # fmt: skip
    """Notches to choose from: throttle-referenced at the fitted hover fundamental
    (``REF`` the hover throttle, ``FM_RAT`` down to the lowest fundamental seen) and fixed
    at the middle of the fundamental's range, each at bandwidths of 0.25, 0.5, 0.75 and 1.0
    of the centre (ArduPilot suggests half)."""
    f0s = [b.f0_hz for b in study.bins if b.f0_hz]
    if not f0s:
        return []
    f_hover = study.f0_of(hover) or float(np.median(f0s))
    ratio = float(np.clip(np.floor(100 * min(f0s) / f_hover) / 100, 0.1, 1.0))
    f_mid = 0.5 * (min(f0s) + max(f0s))
    out = []
    for k in (0.25, 0.5, 0.75, 1.0):
        out.append(HarmonicNotch(round(f_hover, 1), round(k * f_hover, 1), attenuation_db,
                                 harmonics, round(hover, 4), 1, ratio))  # fmt: skip
        out.append(HarmonicNotch(round(f_mid, 1), round(k * f_mid, 1), attenuation_db,
                                 harmonics, 0.0, 0, 1.0))  # fmt: skip
    return out


def harmonics_mask(harmonics: Sequence[Harmonic], pre: Sequence[dict], floor_db: float) -> int:
    """``INS_HNTCH_HMNCS``: the (at most three) harmonics whose estimated pre-filter level
    stands highest above the floor, of those at least 10 dB above it."""
    level = {}
    for r in pre:
        if r["kind"].startswith("motor harmonic"):
            n = int(r["kind"].split()[-1])
            level[n] = max(level.get(n, -np.inf), r["pre_db"])
    strong = sorted((n for n in level if level[n] - floor_db >= 10.0), key=lambda n: -level[n])
    chosen = sorted(strong[:MAX_HARMONICS]) or [h.order for h in harmonics[:1]] or [1]
    return sum(1 << (n - 1) for n in chosen)


def _cutoff_for(fset: FilterSet, peaks: Sequence[tuple[float, float]], target_db: float,
                lo: float, hi: float) -> float:  # fmt: skip
    """The highest gyro low-pass cutoff (5 Hz steps in [lo, hi]) with which every
    ``(frequency, throttle)`` gets ``target_db`` from the whole gyro filter set."""
    best = lo
    for fc in np.arange(lo, hi + 1e-9, 5.0):
        trial = replace(fset, gyro_lpf_hz=float(fc))
        if all(-trial.gyro_gain_db([f], thr)[0] >= target_db for f, thr in peaks):
            best = float(fc)
    return best


def _lpf_lag(cutoff_hz: float, f_hz: float, fs: float) -> float:
    return float(-digital.phase_deg([digital.lowpass2p(cutoff_hz, fs)], [f_hz], fs)[0])


def _cutoff_with_lag(lag_deg: float, f_hz: float, fs: float) -> float:
    """The lowest gyro low-pass cutoff (5 Hz steps) whose lag at ``f_hz`` is at most ``lag_deg``."""
    for fc in np.arange(5.0, 0.45 * fs, 5.0):
        if _lpf_lag(float(fc), f_hz, fs) <= lag_deg + 1e-6:
            return float(fc)
    return float(0.45 * fs)


def recommend(study: spectra.ThrottleStudy, current: FilterSet, hover: float,
              crossover_hz: float, pre: Sequence[dict], floor_db: float,
              measured_pre: bool = True, design_notch: bool = True) -> dict:  # fmt: skip
    """The recommended filter set and what it does, against the current one.

    Returns a dict: ``filters`` (the :class:`FilterSet`), ``params``, ``notch_choice``
    (every candidate notch with its worst-case attenuation of the harmonics and its phase
    lag at the crossover), ``peaks`` (each peak's attenuation by the current and the
    recommended filters), ``phase_lag_deg`` (current and recommended, per path and filter).
    ``design_notch`` False keeps the current notches (a spectrum logged slower than the
    filters run may show aliases, not the motors' frequencies).
    """
    fs = current.gyro_rate_hz
    harmonics = harmonics_seen(study)
    mask = harmonics_mask(harmonics, pre, floor_db)
    chosen = [h for h in harmonics if mask >> (h.order - 1) & 1]
    table = []
    for n in notch_candidates(study, hover, mask) if design_notch else []:
        worst = _worst_notch_db(n, chosen, fs)
        lag = -digital.phase_deg(n.sections(fs, hover), [crossover_hz], fs)[0]
        table.append({"notch": n, "worst_attenuation_db": worst, "phase_lag_deg": float(lag)})
    # of the notches taking every chosen harmonic HARMONIC_TARGET_DB down at every throttle
    # flown, the one with the least phase lag at the crossover; when none does, the deepest
    notch = None
    if table:
        enough = [r for r in table if r["worst_attenuation_db"] >= HARMONIC_TARGET_DB]
        pick = (min(enough, key=lambda r: r["phase_lag_deg"]) if enough
                else max(table, key=lambda r: r["worst_attenuation_db"]))  # fmt: skip
        notch = pick["notch"]
    # the designed notch where the autopilot puts one (a harmonic or a static notch)
    rec = current.model.with_notch(current, notch) if design_notch else current
    # the gyro low-pass: what no notch covers (fixed resonances, harmonics left out)
    uncovered = [(r["f_hz"], r["throttle"]) for r in pre
                 if r["kind"] == "fixed resonance"
                 or (r["kind"].startswith("motor harmonic")
                     and not mask >> (int(r["kind"].split()[-1]) - 1) & 1)]  # fmt: skip
    hi = min(0.25 * current.loop_rate_hz, 0.45 * fs)  # above it the low-pass does little
    if not measured_pre:
        # a post-filter log shows nothing of what the current low-pass removed: raise it no
        # more than twice (PX4's guide raises IMU_GYRO_CUTOFF a step per flight, too)
        hi = min(hi, 2.0 * current.gyro_lpf_hz)
    # ...but no more lag at the crossover than the current one has, or LPF_LAG_DEG if more
    lo = _cutoff_with_lag(
        max(LPF_LAG_DEG, _lpf_lag(current.gyro_lpf_hz, crossover_hz, fs)), crossover_hz, fs
    )
    lo = min(lo, hi)
    cutoff = _cutoff_for(rec, uncovered, RESONANCE_TARGET_DB, lo, hi) if uncovered else hi
    rec = replace(rec, gyro_lpf_hz=cutoff)
    # the D-term low-pass: half the gyro low-pass (ArduPilot's tuning guide; PX4 alike)
    rec = replace(rec, dterm_lpf_hz=round(cutoff / 2.0, 1))
    rows = []
    for r in pre:
        rows.append(r | {
            "recommended_gain_db": bin_gain_db(rec, r["f_hz"], _bin_of(study, r["throttle"])),
        })  # fmt: skip
    lags = {
        name: {path: {"total": phase_lag_deg(fs_, crossover_hz, hover, path),
                      "by_filter": phase_lags(fs_, crossover_hz, hover, path)}
               for path in ("feedback", "d")}
        for name, fs_ in (("current", current), ("recommended", rec))
    }  # fmt: skip
    return {"filters": rec, "params": rec.params(), "notch_choice": table, "peaks": rows,
            "harmonics": harmonics, "hover_throttle": hover, "crossover_hz": crossover_hz,
            "phase_lag_deg": lags}  # fmt: skip
