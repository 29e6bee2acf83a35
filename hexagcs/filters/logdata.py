"""Fast gyro samples, throttle and rotor speed from a flight log, for spectra.

Where a log keeps them is its autopilot's: :func:`read` finds the profile of the log's
kind (:func:`hexagcs.autopilots.log_profile`) and asks its filter model
(``FilterModel.read_gyro``): ArduPilot's DataFlash batch sampler, raw IMU, IMU and RATE
records in :mod:`hexagcs.autopilots.arducopter.gyrolog`, PX4's ULog topics in
:mod:`hexagcs.autopilots.px4.filters`.

Continuous series are cut into batches of :data:`CHUNK` samples at gaps (:func:`chunks`),
so that every source is a list of :class:`GyroBatch`. A log without fast gyro data gets a
warning that names the parameters to set (the model's ``fast_data_warning``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hexagcs.logfiles import kind_of
from hexagcs.logfiles.flightlog import LogError

if TYPE_CHECKING:
    from hexagcs.autopilots.filtermodel import FilterModel

#: Samples per batch a continuous series is cut into (the batch sampler's usual count).
CHUNK = 1024
#: Below this sample rate the gyro says nothing about motor noise: no analysis.
MIN_RATE_HZ = 200.0
#: Below this rate motor harmonics fold over Nyquist: analysed, with a warning.
FAST_RATE_HZ = 1000.0


@dataclass(frozen=True)
class GyroBatch:
    """Contiguous gyro samples: start time (s), rate (Hz), ``xyz`` (n x 3, rad/s); ``lsb``
    the resolution they were logged at (rad/s; 0 for floats): ArduPilot's batch sampler
    writes integers, ``1/mul`` rad/s apart."""

    t0: float
    fs: float
    xyz: np.ndarray
    post_filter: bool
    sensor: int = 0
    lsb: float = 0.0

    @property
    def t1(self) -> float:
        return self.t0 + len(self.xyz) / self.fs


@dataclass
class GyroLog:
    """What :func:`read` found: gyro batches, throttle, rotor speed, parameters; ``model``
    the filter model of the autopilot that wrote the log."""

    path: Path
    autopilot: str
    source: str
    batches: list[GyroBatch]
    params: dict[str, float]
    throttle: tuple[np.ndarray, np.ndarray] | None = None  # (t, 0..1)
    rotor_hz: tuple[np.ndarray, np.ndarray] | None = None  # (t, Hz), mean over motors
    fft_peaks: tuple[np.ndarray, np.ndarray] | None = None  # onboard FFT: (t, Hz), first peak
    airborne: list[tuple[float, float]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    model: FilterModel | None = field(default=None, repr=False, compare=False)
    #: Messages the autopilot's logger dropped while the gyro was logged (None: not known).
    dropped: int | None = None

    def pre(self) -> list[GyroBatch]:
        return [b for b in self.batches if not b.post_filter]

    def post(self) -> list[GyroBatch]:
        return [b for b in self.batches if b.post_filter]

    def throttle_of(self, batch: GyroBatch) -> float:
        """Mean throttle over a batch (NaN without throttle)."""
        if self.throttle is None:
            return float("nan")
        t, thr = self.throttle
        tt = np.linspace(batch.t0, batch.t1, 16)
        return float(np.mean(np.interp(tt, t, thr)))

    def rotor_of(self, batch: GyroBatch) -> float:
        """Mean rotor speed (Hz) over a batch (NaN without ESC/RPM data)."""
        if self.rotor_hz is None:
            return float("nan")
        t, hz = self.rotor_hz
        sel = (t >= batch.t0 - 0.1) & (t <= batch.t1 + 0.1)
        return float(np.mean(hz[sel])) if sel.any() else float("nan")

    def steady_rotors(self, batches: list[GyroBatch], band: float) -> list[GyroBatch]:
        """The ``batches`` whose rotor speed stays within ``band`` (a share) of the batches'
        median rotor speed throughout; all of them where the log has no rotor speed or
        fewer than two would be left. A take-off or a landing can have the hover's mean
        throttle while its rotors sweep the motor harmonics through every lower frequency:
        on hexa-sitl's smoke flight a batch of mean throttle 0.55 (the hover 0.58) held
        rotors at 34-72 Hz around a 64 Hz hover."""
        if self.rotor_hz is None or len(batches) < 3:
            return batches
        ref = np.nanmedian([self.rotor_of(b) for b in batches])
        if not np.isfinite(ref) or ref <= 0:
            return batches
        t, hz = self.rotor_hz
        kept = []
        for b in batches:
            x = hz[(t >= b.t0) & (t <= b.t1)]
            if not x.size or (x.min() >= (1 - band) * ref and x.max() <= (1 + band) * ref):
                kept.append(b)
        return kept if len(kept) >= 2 else batches


def read(path: str | os.PathLike, model: FilterModel | None = None) -> GyroLog:
    """The gyro batches of a DataFlash or ULog file, read by its autopilot's filter model
    (``model``; default the one of the log's kind), with the warnings on their rate
    (LogError if the file is neither)."""
    from hexagcs.autopilots import log_profile

    if model is None:
        model = log_profile(kind_of(path)).filter_model()
    out = model.read_gyro(Path(path))
    out.model = model
    rate_warnings(out)
    return out


def chunks(t: np.ndarray, xyz: np.ndarray, post: bool, sensor: int = 0) -> list[GyroBatch]:
    """Cut a time series at gaps (> 3 median intervals) into batches of :data:`CHUNK`."""
    if t.size < 64:
        return []
    dt = np.diff(t)
    med = float(np.median(dt))
    if not med > 0:
        return []
    cuts = np.concatenate([[0], np.flatnonzero(dt > 3 * med) + 1, [t.size]])
    out = []
    for s, e in zip(cuts[:-1], cuts[1:], strict=True):
        for k in range(s, e - CHUNK // 4, CHUNK):
            seg = slice(k, min(k + CHUNK, e))
            n = seg.stop - seg.start
            if n >= CHUNK // 4:
                fs = (n - 1) / (t[seg.stop - 1] - t[seg.start]) if n > 1 else 1 / med
                out.append(GyroBatch(float(t[seg.start]), float(fs), xyz[seg], post, sensor))
    # one length for all (one spectral resolution): the full chunks, when there are any
    full = [b for b in out if len(b.xyz) == CHUNK]
    return full or out


def rate_warnings(g: GyroLog) -> None:
    """Add to ``g``'s warnings what its gyro's rate allows (and drop batches too slow for
    motor noise), with what its autopilot's filter model says to set; and what the messages
    its logger dropped did to the gyro."""
    model = g.model
    if g.dropped and (note := model.dropped_warning(g.dropped, g.source)):
        g.warnings.append(note)
    if not g.batches:
        g.warnings.append(model.fast_data_warning("no gyro samples in the log"))
        return
    fs = float(np.median([b.fs for b in g.batches]))
    if fs < MIN_RATE_HZ:
        g.warnings.append(model.fast_data_warning(
            f"the gyro is logged at {fs:.0f} Hz only ({g.source}), too slow for motor noise"))  # fmt: skip
        g.batches = []
    elif fs < FAST_RATE_HZ and g.source not in model.sensor_rate_sources:
        g.warnings.append(model.fast_data_warning(
            f"the gyro is logged at {fs:.0f} Hz ({g.source}): noise above "
            f"{fs / 2:.0f} Hz folds back into the spectrum"))  # fmt: skip
    if g.throttle is None:
        g.warnings.append("no throttle in the log: the spectra are not split by throttle")


def require(g: GyroLog) -> GyroLog:
    """``g`` if it has gyro batches to analyse, else LogError with its warnings."""
    if not g.batches:
        raise LogError(f"{g.path.name}: nothing to analyse: " + "; ".join(g.warnings))
    return g
