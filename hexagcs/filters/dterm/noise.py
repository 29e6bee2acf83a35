"""The rate PID's D term in hover, from gyro already through the gyro filters.

The D term of the rate PID (4.5) is KD times the derivative of the filtered gyro, read at
the loop's ticks; its RMS above the vehicle's own motion (:data:`NOISE_FROM_HZ`) is the
D-term noise that reaches the motors. Everything here is pure.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hexagcs.filters import digital
from hexagcs.filters.dterm.sensitivity import reshaped
from hexagcs.filters.filterset import FilterSet
from hexagcs.filters.spectra import AXES

#: The first share of each batch is left out of the D-term noise (the filters' start).
SETTLE_SHARE = 0.25
#: The D-term noise is the D term's RMS above this frequency (Hz; at most a quarter of the
#: loop rate): below it is the vehicle's own motion, which the D term is there to damp.
NOISE_FROM_HZ = 20.0


def dterm_noise(filtered: Sequence[np.ndarray], fs: float, fset: FilterSet, kd: float,
                axis: str, weight: Callable[[np.ndarray], np.ndarray] | None = None,
                ) -> float | None:  # fmt: skip
    """RMS of the rate PID's D term in hover (the output's unit: ArduPilot's PIDR.D) from
    gyro batches already through the gyro filters: read at the loop rate (the loop takes
    the latest sample), the D path's filters (error filter, D-term low-pass), the
    derivative over a loop period, times KD. ``weight``: the gain (of the frequency in Hz)
    other gains would put on the gyro the batches were flown with
    (:func:`hexagcs.filters.dterm.sensitivity.sensitivity_change`); None keeps the flown
    one. None without batches."""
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
