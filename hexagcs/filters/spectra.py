"""Gyro spectra from batches, their peaks, the motor harmonics and the frame's resonances.

* :func:`welch`: the power spectral density of each axis by Welch's method on each batch
  (Hann window, half overlap), averaged over the batches; its resolution is the bin spacing
  ``fs / nperseg``.
* :func:`find_peaks`: peaks of the three axes' summed density standing out of the floor.
* :func:`fundamental`: the motor fundamental of one spectrum: the peak whose integer
  multiples explain the most of the other peaks.
* :func:`by_throttle`: spectra over throttle bins, the fundamental in each, the exponent
  ``p`` of ``f0 ~ throttle^p`` (a throttle-referenced notch assumes 0.5), and the fixed
  resonances: peaks that stay at one frequency while the fundamental moves and are no
  harmonic of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from hexagcs.filters.logdata import GyroBatch
from hexagcs.ident.spectra import psd

AXES = ("roll", "pitch", "yaw")
#: The lowest frequency a peak is looked for at (below it: the vehicle's own motion).
FMIN_HZ = 20.0
#: A peak within this fraction of ``n f0`` (times ``n``) is the n-th motor harmonic.
HARMONIC_TOL = 0.06


@dataclass(frozen=True)
class Spectrum:
    """Welch PSD per axis (``psd``: n_f x 3, (rad/s)^2/Hz) over ``n_batches`` batches."""

    f: np.ndarray
    psd: np.ndarray
    fs: float
    resolution_hz: float
    n_batches: int

    def total_db(self) -> np.ndarray:
        """10 log10 of the summed density of the three axes."""
        return 10.0 * np.log10(np.maximum(self.psd.sum(1), 1e-20))

    def level_db(self, f_hz: float, axis: int | None = None) -> float:
        """Density (dB) at the bin nearest ``f_hz``: the three axes summed, or one axis."""
        i = int(np.argmin(np.abs(self.f - f_hz)))
        p = self.psd[i].sum() if axis is None else self.psd[i, axis]
        return float(10.0 * np.log10(max(p, 1e-20)))


@dataclass(frozen=True)
class Peak:
    """A spectral peak: frequency (Hz), level (dB, summed axes), per-axis levels, prominence."""

    f_hz: float
    level_db: float
    axes_db: tuple[float, float, float]
    prominence_db: float
    kind: str = "unknown"  # "motor harmonic N", "fixed resonance", "unknown"


def welch(batches: Sequence[GyroBatch], nperseg: int | None = None) -> Spectrum:
    """Average Welch PSD over batches (all at about one rate; the mean rate is used)."""
    if not batches:
        raise ValueError("no batches")
    n = min(len(b.xyz) for b in batches)
    nper = min(nperseg or 1024, n)
    fs = float(np.mean([b.fs for b in batches]))
    acc = None
    for b in batches:
        cols = [psd(b.xyz[:, ax], fs, nper) for ax in range(3)]
        p = np.stack([c[1] for c in cols], 1)
        acc = p if acc is None else acc + p
    return Spectrum(cols[0][0], acc / len(batches), fs, fs / nper, len(batches))


def find_peaks(spec: Spectrum, prominence_db: float = 6.0, fmin: float = FMIN_HZ,
               max_peaks: int = 8, above_floor_db: float = 10.0) -> list[Peak]:  # fmt: skip
    """The strongest peaks above ``fmin`` standing ``prominence_db`` out of their
    surroundings and ``above_floor_db`` over the floor (the median level above ``fmin``),
    by frequency. The floor test keeps the noise's own random bumps out."""
    db = spec.total_db()
    idx, props = signal.find_peaks(db, prominence=prominence_db)
    floor = float(np.median(db[spec.f >= fmin]))
    keep = (spec.f[idx] >= fmin) & (db[idx] >= floor + above_floor_db)
    idx, prom = idx[keep], props["prominences"][keep]
    order = np.argsort(-db[idx])[:max_peaks]
    out = []
    for k in sorted(order, key=lambda j: idx[j]):
        i = idx[k]
        axes = tuple(float(10 * np.log10(max(v, 1e-20))) for v in spec.psd[i])
        out.append(Peak(float(spec.f[i]), float(db[i]), axes, float(prom[k])))
    return out


def harmonic_of(f_hz: float, f0: float, tol: float, max_order: int = 8) -> int:
    """The harmonic order ``n`` with ``|f - n f0| <= tol`` (0 when none)."""
    if not f0 > 0:
        return 0
    n = int(round(f_hz / f0))
    return n if 1 <= n <= max_order and abs(f_hz - n * f0) <= tol else 0


def harmonic_score(spec: Spectrum, f0: float, orders: int = 3) -> float:
    """How much ``f0`` and its multiples stand above the spectrum's floor (its median level
    above :data:`FMIN_HZ`), in dB summed: the level at ``f0``, and half the level of the
    highest local maximum (3 dB prominence) within 6 % of each ``n f0`` (at least two bins),
    ``n`` up to ``orders``. Halving the harmonics keeps a weak low peak with noise near its
    multiples from outscoring a strong one."""
    db = spec.total_db()
    floor = float(np.median(db[spec.f >= FMIN_HZ]))
    idx, _ = signal.find_peaks(db, prominence=3.0)
    total = max(spec.level_db(f0) - floor, 0.0)
    for n in range(2, orders + 1):
        tol = max(2 * spec.resolution_hz, HARMONIC_TOL * n * f0)
        near = [db[i] for i in idx if abs(spec.f[i] - n * f0) <= tol]
        if near:
            total += 0.5 * max(float(max(near)) - floor, 0.0)
    return total


def fundamental(spec: Spectrum, peaks: Sequence[Peak]) -> float | None:
    """The motor fundamental: the peak of the highest :func:`harmonic_score` (a tie goes to
    the lower one); None without peaks."""
    if not peaks:
        return None
    return max(sorted(p.f_hz for p in peaks), key=lambda f: harmonic_score(spec, f) - 1e-9 * f)


@dataclass
class ThrottleBin:
    """Batches of one throttle range, their spectrum, peaks and motor fundamental."""

    lo: float
    hi: float
    throttle: float
    rotor_hz: float
    spectrum: Spectrum
    peaks: list[Peak]
    f0_hz: float | None
    throttles: tuple[float, ...] = ()  # each batch's mean throttle


@dataclass
class ThrottleStudy:
    """How the peaks move with throttle (see :func:`by_throttle`)."""

    bins: list[ThrottleBin]
    exponent: float | None  # p of f0 ~ throttle^p, fitted over the bins
    f0_at: float | None  # coefficient k of f0 = k throttle^p
    rotor_ratio: float | None  # f0 / rotor speed where ESC/RPM data are logged
    fixed: list[float] = field(default_factory=list)  # fixed resonances (Hz)
    throttle_span_ok: bool = False  # the throttle range flown can tell fixed peaks apart

    def f0_of(self, throttle: float) -> float | None:
        """The fitted fundamental at a throttle."""
        if self.exponent is None or self.f0_at is None or not throttle > 0:
            return None
        return float(self.f0_at * throttle**self.exponent)


def by_throttle(batches: Sequence[GyroBatch], throttles: np.ndarray, n_bins: int = 5,
                rotor: np.ndarray | None = None, nperseg: int | None = None) -> ThrottleStudy:  # fmt: skip
    """Spectra over ``n_bins`` throttle bins of equal batch counts (motors running only:
    throttle above 0), the fundamental in each, its fit to throttle, the fixed peaks.

    The fundamental is found once on the spectrum of all running batches, then in each bin
    within -40 %/+60 % of it (the strongest local maximum there whose harmonics score best),
    so that one bin's weak fundamental is not replaced by its second harmonic.
    """
    thr = np.asarray(throttles, dtype=float)
    run = np.flatnonzero(np.isfinite(thr) & (thr > 0.02))
    rot = np.full(thr.shape, np.nan) if rotor is None else np.asarray(rotor, dtype=float)
    n_bins = max(1, min(n_bins, run.size // 2))
    bins: list[ThrottleBin] = []
    study = ThrottleStudy(bins, None, None, None)
    if not run.size:
        return study
    whole = welch([batches[i] for i in run], nperseg)
    f_all = fundamental(whole, find_peaks(whole))
    order = run[np.argsort(thr[run])]
    for part in np.array_split(order, n_bins):
        if part.size == 0:
            continue
        spec = welch([batches[i] for i in part], nperseg)
        pk = find_peaks(spec)
        f0 = _fundamental_near(spec, f_all) if f_all else fundamental(spec, pk)
        rr = rot[part]
        bins.append(ThrottleBin(float(thr[part].min()), float(thr[part].max()),
                                float(np.mean(thr[part])),
                                float(np.nanmean(rr)) if np.isfinite(rr).any() else float("nan"),
                                spec, pk, f0, tuple(float(v) for v in thr[part])))  # fmt: skip
    # a peak can be told fixed only where the throttle flown would have moved a motor's
    # peak (as sqrt(throttle) does) by more than two bins
    lo, hi = float(thr[run].min()), float(thr[run].max())
    f_ref = f_all or 0.0
    study.throttle_span_ok = f_ref * (np.sqrt(hi / lo) - 1.0) > 2 * whole.resolution_hz
    study.fixed = _fixed_peaks(bins) if study.throttle_span_ok else []
    for b in bins:
        b.peaks = [_classify(p, b, study.fixed) for p in b.peaks]
        b.f0_hz = _refined(b)
    good = [b for b in bins if b.f0_hz]
    if len(good) >= 2 and max(b.throttle for b in good) > 1.1 * min(b.throttle for b in good):
        p, c = np.polyfit(np.log([b.throttle for b in good]), np.log([b.f0_hz for b in good]), 1)
        study.exponent, study.f0_at = float(p), float(np.exp(c))
    elif good:
        study.exponent, study.f0_at = 0.0, float(good[0].f0_hz)
    with_rot = [b for b in good if np.isfinite(b.rotor_hz) and b.rotor_hz > 0]
    if with_rot:
        study.rotor_ratio = float(np.median([b.f0_hz / b.rotor_hz for b in with_rot]))
    return study


def _refined(b: ThrottleBin) -> float | None:
    """The fundamental from all the bin's harmonics: ``f_n / n`` averaged with the peaks'
    prominences as weights (each peak is only as exact as the resolution; the higher
    harmonics pin the fundamental down ``n`` times finer)."""
    pairs = [(p.f_hz / int(p.kind.split()[-1]), p.prominence_db * int(p.kind.split()[-1]))
             for p in b.peaks if p.kind.startswith("motor harmonic")]  # fmt: skip
    if not pairs:
        return b.f0_hz
    return float(sum(f * w for f, w in pairs) / sum(w for _, w in pairs))


def _fundamental_near(spec: Spectrum, f_ref: float) -> float | None:
    """The fundamental of one spectrum near ``f_ref``: of the local maxima in
    ``[0.6, 1.6] f_ref`` standing 3 dB out, the one whose first three harmonics are
    strongest above the floor (median level) in sum."""
    idx, _ = signal.find_peaks(spec.total_db(), prominence=3.0)
    idx = [i for i in idx if 0.6 * f_ref <= spec.f[i] <= 1.6 * f_ref]
    if not idx:
        return None
    return float(max((spec.f[i] for i in idx), key=lambda f: harmonic_score(spec, f)))


def _fixed_peaks(bins: Sequence[ThrottleBin]) -> list[float]:
    """Frequencies seen in at least two bins within two resolutions that are no harmonic
    of their bin's fundamental: they stay where the motors' peaks move."""
    if len(bins) < 2:
        return []
    res = max(b.spectrum.resolution_hz for b in bins)
    cands = []
    for b in bins:
        for p in b.peaks:
            tol = max(2 * res, HARMONIC_TOL * (b.f0_hz or 1.0))
            if not harmonic_of(
                p.f_hz, b.f0_hz or 0.0, tol * max(1, round(p.f_hz / (b.f0_hz or 1.0)))
            ):
                cands.append(p.f_hz)
    fixed: list[float] = []
    for f in sorted(cands):
        near = [g for g in cands if abs(g - f) <= 2 * res]
        if len(near) >= 2 and not any(abs(f - x) <= 2 * res for x in fixed):
            fixed.append(float(np.median(near)))
    return fixed


def _classify(p: Peak, b: ThrottleBin, fixed: Sequence[float]) -> Peak:
    res = b.spectrum.resolution_hz
    if any(abs(p.f_hz - f) <= 2 * res for f in fixed):
        kind = "fixed resonance"
    else:
        tol = max(2 * res, HARMONIC_TOL * (b.f0_hz or 1.0))
        n = harmonic_of(p.f_hz, b.f0_hz or 0.0, tol * max(1, round(p.f_hz / (b.f0_hz or 1.0))))
        kind = f"motor harmonic {n}" if n else "unknown"
    return Peak(p.f_hz, p.level_db, p.axes_db, p.prominence_db, kind)
