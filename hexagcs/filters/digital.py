"""The digital filters autopilots run on the gyro and in the rate PID, at their sample rate.

Each filter is a list of second-order sections ``(b, a)`` (numpy arrays, ``a[0] == 1``), the
form scipy.signal uses, so that :func:`response` and :func:`apply` serve every filter:

* :func:`lowpass2p`: ArduPilot's ``LowPassFilter2p`` (``INS_GYRO_FILTER``) and PX4's
  ``math::LowPassFilter2p`` (``IMU_GYRO_CUTOFF``, ``IMU_DGYRO_CUTOFF``): a second-order
  Butterworth by the bilinear transform with the cutoff pre-warped (``tan(pi fc/fs)``).
* :func:`lowpass1`: ArduPilot's first-order ``LowPassFilter`` as AC_PID applies it to the
  target, error and derivative (``FLTT``, ``FLTE``, ``FLTD``): ``y += (x - y) alpha`` with
  ``alpha = dt / (dt + 1/(2 pi fc))``.
* :func:`notch_a_q`, :func:`notch`: ArduPilot's ``NotchFilter``: the centre, the bandwidth
  (Hz) and the attenuation at the centre (dB) give ``A = 10^(-att/40)`` and ``Q``; the
  biquad has gain ``A^2`` at the centre.
* :func:`notch_px4`: PX4's ``math::NotchFilter`` (``IMU_GYRO_NF0_FRQ``/``_BW``), a notch of
  infinite depth whose -3 dB width is the bandwidth.
* :func:`harmonic_centres`, :func:`throttle_centre`, :func:`harmonic_notch_apply`:
  ArduPilot's ``HarmonicNotchFilter``: one notch per harmonic of the bit mask
  ``INS_HNTCH_HMNCS`` (two with the double-notch option), all with the fundamental's ``A``
  and ``Q`` (so the bandwidth grows with the harmonic), the fundamental kept below 0.48 of
  the sample rate and a harmonic left out above it; in throttle mode the fundamental is
  ``INS_HNTCH_FREQ * max(INS_HNTCH_FM_RAT, sqrt(throttle / INS_HNTCH_REF))``; each notch's
  centre moves by at most 5 % per update, as ArduPilot's ``NotchFilter`` slews it.

Frequencies are in Hz (the autopilots' parameters are), everything else is SI.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import signal

from hexagcs.tune.controllers.base import first_order_lowpass_alpha

#: One second-order section: numerator and denominator, ``a[0] == 1``.
Section = tuple[np.ndarray, np.ndarray]

#: ArduPilot keeps a harmonic notch's fundamental below this fraction of the sample rate and
#: leaves out a harmonic above it.
NYQUIST_FRACTION = 0.48
#: ArduPilot's largest change of a notch's centre per update, as a fraction.
NOTCH_MAX_SLEW = 0.05
#: ArduPilot updates a dynamic notch at this rate unless INS_HNTCH_OPTS asks for the loop rate.
NOTCH_UPDATE_HZ = 200.0

PASS: Section = (np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))


def lowpass2p(cutoff_hz: float, fs: float) -> Section:
    """Second-order low-pass of ArduPilot's ``LowPassFilter2p`` and PX4's ``LowPassFilter2p``.

    Parameters
    ----------
    cutoff_hz
        The -3 dB frequency (Hz); 0 or less, or at or above ``fs/2``, gives a pass-through
        (both autopilots disable the filter there).
    fs
        The rate the filter runs at (Hz).
    """
    if not (0.0 < cutoff_hz < 0.5 * fs):
        return PASS
    ohm = np.tan(np.pi * cutoff_hz / fs)
    k = 2.0 * np.cos(np.pi / 4.0) * ohm  # sqrt(2) ohm: the Butterworth damping
    c = 1.0 + k + ohm * ohm
    b0 = ohm * ohm / c
    b = np.array([b0, 2.0 * b0, b0])
    a = np.array([1.0, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - k + ohm * ohm) / c])
    return b, a


def lowpass1(cutoff_hz: float, fs: float) -> Section:
    """First-order low-pass of ArduPilot's ``LowPassFilter`` run every ``1/fs`` seconds.

    ``y[n] = y[n-1] + alpha (x[n] - y[n-1])``, ``alpha = dt/(dt + 1/(2 pi fc))``; a cutoff of
    0 or less passes the signal through (AC_PID's ``FLTx = 0``).
    """
    if cutoff_hz <= 0.0 or fs <= 0.0:
        return PASS
    alpha = first_order_lowpass_alpha(cutoff_hz, 1.0 / fs)
    return np.array([alpha, 0.0, 0.0]), np.array([1.0, alpha - 1.0, 0.0])


def lowpass1_exact(cutoff_hz: float, fs: float) -> Section:
    """First-order low-pass by the exact discretisation of ``1/(1 + s/(2 pi fc))``:
    ``y += (x - y) alpha`` with ``alpha = 1 - exp(-2 pi fc / fs)`` (hexa-sitl's gyro filter
    with ``INS_GYRO_FLT_ORD 1``); a cutoff of 0 or less passes the signal through."""
    if cutoff_hz <= 0.0 or fs <= 0.0:
        return PASS
    alpha = 1.0 - np.exp(-2.0 * np.pi * cutoff_hz / fs)
    return np.array([alpha, 0.0, 0.0]), np.array([1.0, alpha - 1.0, 0.0])


def notch_a_q(centre_hz: float, bandwidth_hz: float, attenuation_db: float) -> tuple[float, float]:
    """ArduPilot's ``A`` (square root of the gain at the centre) and quality factor ``Q``.

    The bandwidth is read as a span of ``2 log2(fc / (fc - bw/2))`` octaves; ``Q`` is 0 (no
    notch) when the centre is not above half the bandwidth.
    """
    a = 10.0 ** (-attenuation_db / 40.0)
    if centre_hz <= 0.5 * bandwidth_hz:
        return a, 0.0
    octaves = 2.0 * np.log2(centre_hz / (centre_hz - 0.5 * bandwidth_hz))
    two = 2.0**octaves
    return a, float(np.sqrt(two) / (two - 1.0))


def notch_aq(centre_hz: float, fs: float, a: float, q: float) -> Section:
    """ArduPilot's notch biquad from its centre, ``A`` and ``Q``; a pass-through where
    ArduPilot leaves the notch off (centre not in ``(0, fs/2)``, or ``Q`` not positive)."""
    if not (0.0 < centre_hz < 0.5 * fs) or q <= 0.0:
        return PASS
    omega = 2.0 * np.pi * centre_hz / fs
    alpha = np.sin(omega) / (2.0 * q)
    a0 = 1.0 + alpha
    b = np.array([1.0 + alpha * a * a, -2.0 * np.cos(omega), 1.0 - alpha * a * a]) / a0
    den = np.array([a0, -2.0 * np.cos(omega), 1.0 - alpha]) / a0
    return b, den


def notch(centre_hz: float, bandwidth_hz: float, attenuation_db: float, fs: float) -> Section:
    """ArduPilot's ``NotchFilter::init``: centre, bandwidth (Hz), attenuation (dB) → biquad."""
    a, q = notch_a_q(centre_hz, bandwidth_hz, attenuation_db)
    return notch_aq(centre_hz, fs, a, q)


def notch_px4(centre_hz: float, bandwidth_hz: float, fs: float) -> Section:
    """PX4's ``math::NotchFilter::setParameters``: a zero at the centre, -3 dB ``bandwidth_hz``
    wide; a centre of 0 or less (``IMU_GYRO_NF0_FRQ = 0``) passes the signal through."""
    if centre_hz <= 0.0 or bandwidth_hz <= 0.0 or fs <= 0.0:
        return PASS
    alpha = np.tan(np.pi * bandwidth_hz / fs)
    beta = -np.cos(2.0 * np.pi * centre_hz / fs)
    a0_inv = 1.0 / (1.0 + alpha)
    b = np.array([1.0, 2.0 * beta, 1.0]) * a0_inv
    a = np.array([1.0, 2.0 * beta * a0_inv, (1.0 - alpha) * a0_inv])
    return b, a


def harmonic_numbers(mask: int) -> list[int]:
    """The harmonics (1 = the fundamental) of ``INS_HNTCH_HMNCS``'s bit mask, in order."""
    return [i + 1 for i in range(16) if int(mask) >> i & 1]


def harmonic_a_q(
    fundamental_hz: float, bandwidth_hz: float, attenuation_db: float, fs: float, double: bool
) -> tuple[float, float, float]:
    """``A``, ``Q`` and the double-notch spread of ArduPilot's ``HarmonicNotchFilter::init``.

    The fundamental is first held in ``[0.52 bw, 0.48 fs]``; a double notch uses half the
    bandwidth for each of its two notches, spread by ``+-bw/(32 fc)`` around the centre.
    """
    fc = min(max(fundamental_hz, 0.52 * bandwidth_hz), NYQUIST_FRACTION * fs)
    a, q = notch_a_q(fc, 0.5 * bandwidth_hz if double else bandwidth_hz, attenuation_db)
    return a, q, bandwidth_hz / (32.0 * fc)


def harmonic_centres(
    fundamental_hz: float, harmonics: int, fs: float, double: bool = False, spread: float = 0.0
) -> list[float]:
    """The centres of the notches ``HarmonicNotchFilter::update`` enables for a fundamental.

    The fundamental is held in ``[1 Hz, 0.48 fs]``; a harmonic (or either notch of a double)
    at or above ``0.48 fs`` is left out. At most six notches, as ArduPilot allocates.
    """
    limit = NYQUIST_FRACTION * fs
    fc = min(max(fundamental_hz, 1.0), limit)
    out: list[float] = []
    budget = 6
    for n in harmonic_numbers(harmonics):
        if budget <= 0:
            break
        budget -= 2 if double else 1
        centre = fc * n
        for c in (centre * (1 - spread), centre * (1 + spread)) if double else (centre,):
            if c < limit:
                out.append(c)
    return out


def throttle_centre(
    freq_hz: float, ref: float, throttle: np.ndarray | float, min_ratio: float = 1.0
) -> np.ndarray:
    """The fundamental of a throttle-referenced notch: ``FREQ * max(FM_RAT, sqrt(thr/REF))``.

    A reference of 0 means no dynamic update (the fundamental stays at ``FREQ``); a negative
    throttle counts as 0, as ArduPilot takes ``max(0, throttle_out)``.
    """
    thr = np.maximum(np.asarray(throttle, dtype=float), 0.0)
    if ref <= 0.0:
        return np.full(thr.shape, float(freq_hz))
    return freq_hz * np.maximum(min_ratio, np.sqrt(thr / ref))


def harmonic_notch_sections(
    fundamental_hz: float,
    bandwidth_hz: float,
    attenuation_db: float,
    harmonics: int,
    fs: float,
    double: bool = False,
) -> list[Section]:
    """The biquads of a harmonic notch held at one fundamental (for its response)."""
    a, q, spread = harmonic_a_q(fundamental_hz, bandwidth_hz, attenuation_db, fs, double)
    return [
        notch_aq(c, fs, a, q)
        for c in harmonic_centres(fundamental_hz, harmonics, fs, double, spread)
    ]


def response(sections: Sequence[Section], f: np.ndarray, fs: float) -> np.ndarray:
    """Complex frequency response of the sections in series at frequencies ``f`` (Hz)."""
    f = np.atleast_1d(np.asarray(f, dtype=float))
    h = np.ones(f.shape, dtype=complex)
    for b, a in sections:
        h *= signal.freqz(b, a, worN=f, fs=fs)[1]
    return h


def gain_db(sections: Sequence[Section], f: np.ndarray, fs: float) -> np.ndarray:
    """``20 log10 |H|`` of the sections at ``f`` (Hz)."""
    return 20.0 * np.log10(np.maximum(np.abs(response(sections, f, fs)), 1e-12))


def phase_deg(sections: Sequence[Section], f: np.ndarray, fs: float) -> np.ndarray:
    """Phase of the sections at ``f`` (Hz), in degrees, unwrapped from 0 Hz (negative: lag)."""
    f = np.atleast_1d(np.asarray(f, dtype=float))
    total = np.zeros(f.shape)
    for sec in sections:
        # unwrap along a fine grid from 0 Hz so that a notch's jump of 180 deg is kept
        grid = np.union1d(np.linspace(0.0, max(float(f.max()), 1e-9), 2048), f)
        ph = np.unwrap(np.angle(response([sec], grid, fs)))
        total += ph[np.searchsorted(grid, f)]
    return np.degrees(total)


def steady_state(sec: Section, x0: float) -> np.ndarray:
    """The state of ``lfilter`` for a section that has seen ``x0`` for ever."""
    b, a = sec
    return signal.lfilter_zi(b, a) * x0


def apply(sections: Sequence[Section], x: np.ndarray, zi: list | None = None):
    """Filter ``x`` through the sections in series; returns ``(y, zf)``.

    ``zi`` is the state per section as returned before (``None``: each section starts as if
    it had seen the first sample for ever, as ArduPilot's notch and PX4's filters reset).
    """
    y = np.asarray(x, dtype=float)
    zf = []
    for i, sec in enumerate(sections):
        z = steady_state(sec, y[0] if y.size else 0.0) if zi is None else zi[i]
        y, z = signal.lfilter(sec[0], sec[1], y, zi=z)
        zf.append(z)
    return y, zf


def slew_limited(centres: np.ndarray, max_slew: float = NOTCH_MAX_SLEW) -> np.ndarray:
    """A sequence of requested notch centres as ArduPilot's notch follows them: each update
    moves at most ``max_slew`` of the current centre down (``1/(1-max_slew)`` up). NaN is a
    notch left out; the next centre after one is taken as asked (the notch restarts)."""
    out = np.array(centres, dtype=float)
    for i in range(1, out.size):
        if np.isfinite(out[i]) and np.isfinite(out[i - 1]):
            lo, hi = out[i - 1] * (1 - max_slew), out[i - 1] / (1 - max_slew)
            out[i] = min(max(out[i], lo), hi)
    return out


def harmonic_notch_apply(
    x: np.ndarray,
    fs: float,
    fundamental_hz: np.ndarray | float,
    bandwidth_hz: float,
    attenuation_db: float,
    harmonics: int,
    double: bool = False,
    update_hz: float = NOTCH_UPDATE_HZ,
    base_hz: float | None = None,
) -> np.ndarray:
    """Filter ``x`` (sampled at ``fs``) through ArduPilot's harmonic notch as it runs.

    Parameters
    ----------
    fundamental_hz
        The fundamental asked for at each sample (an array as long as ``x``), or one value.
        It is read every ``fs/update_hz`` samples (ArduPilot's update rate), slewed as
        :func:`slew_limited` says, and the notches keep their past inputs and outputs
        across an update (ArduPilot's direct form I), which ``lfiltic`` carries over.
    base_hz
        ``INS_HNTCH_FREQ``, from which ``A`` and ``Q`` are computed once (ArduPilot's
        ``init``); default: the first fundamental.
    """
    x = np.asarray(x, dtype=float)
    fund = np.broadcast_to(np.asarray(fundamental_hz, dtype=float), x.shape)
    if x.size == 0:
        return x.copy()
    base = float(fund[0]) if base_hz is None else float(base_hz)
    a, q, spread = harmonic_a_q(base, bandwidth_hz, attenuation_db, fs, double)
    step = max(1, int(round(fs / update_hz)))
    starts = np.arange(0, x.size, step)
    orders = harmonic_numbers(harmonics)
    n_notch = len(harmonic_centres(base, harmonics, fs, double, spread)) if orders else 0
    y = x.copy()
    if n_notch == 0:
        return y
    # Each notch slot follows its own centre; a slot whose centre leaves the band passes.
    per_slot = _slot_centres(fund[starts], harmonics, fs, double, spread)
    for slot in range(per_slot.shape[1]):
        y = _run_slot(y, slew_limited(per_slot[:, slot]), starts, fs, a, q)
    return y


def _slot_centres(fund, harmonics, fs, double, spread) -> np.ndarray:
    """Centre of each notch slot at each update (NaN where ArduPilot leaves it out)."""
    limit = NYQUIST_FRACTION * fs
    rows = []
    for f in fund:
        fc = min(max(float(f), 1.0), limit)
        row = []
        for n in harmonic_numbers(harmonics)[: 3 if double else 6]:
            cs = (fc * n * (1 - spread), fc * n * (1 + spread)) if double else (fc * n,)
            row.extend(c if c < limit else np.nan for c in cs)
        rows.append(row)
    return np.array(rows, dtype=float)


def notch_aq_many(centres_hz: np.ndarray, fs: float, a: float, q: float):
    """:func:`notch_aq` for an array of centres: numerators and denominators as rows
    (``den[:, 0]`` = 1); a pass-through row where the centre is NaN or out of band."""
    c = np.asarray(centres_hz, dtype=float)
    b = np.tile(PASS[0], (c.size, 1))
    den = np.tile(PASS[1], (c.size, 1))
    on = np.isfinite(c) & (c > 0.0) & (c < 0.5 * fs)
    if q <= 0.0:
        return b, den
    omega = 2.0 * np.pi * c[on] / fs
    alpha = np.sin(omega) / (2.0 * q)
    a0 = 1.0 + alpha
    cos2 = -2.0 * np.cos(omega) / a0
    b[on] = np.stack([(1.0 + alpha * a * a) / a0, cos2, (1.0 - alpha * a * a) / a0], axis=1)
    den[on] = np.stack([np.ones_like(a0), cos2, (1.0 - alpha) / a0], axis=1)
    return b, den


def _run_slot(x, centres, starts, fs, a, q) -> np.ndarray:
    """One notch whose coefficients change at ``starts``; its past two inputs and outputs
    carry over every change (direct form I)."""
    from hexagcs.filters.kernels import df1_segments

    b, den = notch_aq_many(centres, fs, a, q)
    return df1_segments(np.ascontiguousarray(x, dtype=float), b, den, np.asarray(starts))
