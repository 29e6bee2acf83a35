"""A vehicle's gyro and rate-PID filters, read from its parameters, and what they cost.

A :class:`FilterSet` holds the filters in the rate feedback path of one axis:

* at the gyro rate: the gyro low-pass (ArduPilot ``INS_GYRO_FILTER``, PX4
  ``IMU_GYRO_CUTOFF``), ArduPilot's harmonic notches (``INS_HNTCH_*``, ``INS_HNTC2_*``),
  PX4's static notches (``IMU_GYRO_NF0_FRQ``/``_BW``, ``IMU_GYRO_NF1_*``) and PX4's D-term
  low-pass on the angular acceleration (``IMU_DGYRO_CUTOFF``, second order);
* at the loop rate: AC_PID's first-order error and derivative filters (``ATC_RAT_*_FLTE``,
  ``ATC_RAT_*_FLTD``).

:func:`phase_lag_deg` is the phase the filters add at a crossover frequency (degrees of lag,
positive): the margin the gains lose to them. The P and I terms see the ``"feedback"``
path, the D term the ``"d"`` path (the feedback path and the D-term filter).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from hexagcs.filters import digital

#: ArduPilot's INS_HNTCH_MODE values.
NOTCH_MODES = {0: "fixed", 1: "throttle", 2: "RPM sensor", 3: "ESC telemetry", 4: "in-flight FFT"}
_AXIS_ARDUPILOT = {"roll": "RLL", "pitch": "PIT", "yaw": "YAW"}


@dataclass(frozen=True)
class HarmonicNotch:
    """ArduPilot's harmonic notch as its ``INS_HNTCH_*`` parameters set it.

    Attributes
    ----------
    freq_hz, bandwidth_hz, attenuation_db
        ``FREQ`` (the fundamental at the reference), ``BW``, ``ATT``.
    harmonics
        ``HMNCS``, a bit mask: bit 0 the fundamental, bit 1 the second harmonic…
    ref, mode, min_ratio
        ``REF``, ``MODE`` (see :data:`NOTCH_MODES`), ``FM_RAT``.
    options
        ``OPTS``: bit 0 double notch, bit 2 update at the loop rate.
    """

    freq_hz: float
    bandwidth_hz: float
    attenuation_db: float
    harmonics: int = 3
    ref: float = 0.0
    mode: int = 1
    min_ratio: float = 1.0
    options: int = 0

    @property
    def double(self) -> bool:
        return bool(self.options & 1)

    def fundamental(self, throttle: np.ndarray | float) -> np.ndarray:
        """The fundamental ArduPilot sets for a throttle (``motors->get_throttle_out()``).

        In throttle mode it follows :func:`~hexagcs.filters.digital.throttle_centre`; in the
        other modes hexagcs has no RPM to follow and holds ``FREQ`` (the notch's lowest
        centre in those modes).
        """
        if self.mode == 1:
            return digital.throttle_centre(self.freq_hz, self.ref, throttle, self.min_ratio)
        return np.full(np.shape(throttle), float(self.freq_hz))

    def sections(self, fs: float, throttle: float) -> list[digital.Section]:
        """The notch's biquads at one throttle, as they run at ``fs``."""
        f0 = float(self.fundamental(throttle))
        a, q, spread = digital.harmonic_a_q(self.freq_hz, self.bandwidth_hz,
                                            self.attenuation_db, fs, self.double)  # fmt: skip
        centres = digital.harmonic_centres(f0, self.harmonics, fs, self.double, spread)
        return [digital.notch_aq(c, fs, a, q) for c in centres]

    def params(self, prefix: str = "INS_HNTCH_") -> dict[str, float]:
        """The parameters that set this notch."""
        return {f"{prefix}ENABLE": 1, f"{prefix}MODE": self.mode, f"{prefix}FREQ": self.freq_hz,
                f"{prefix}BW": self.bandwidth_hz, f"{prefix}ATT": self.attenuation_db,
                f"{prefix}HMNCS": self.harmonics, f"{prefix}REF": self.ref,
                f"{prefix}FM_RAT": self.min_ratio, f"{prefix}OPTS": self.options}  # fmt: skip


@dataclass(frozen=True)
class FilterSet:
    """The filters in one axis's rate feedback path (see the module docstring).

    Cutoffs of 0 are filters switched off; frequencies in Hz.
    """

    autopilot: str
    gyro_rate_hz: float
    loop_rate_hz: float
    gyro_lpf_hz: float = 0.0
    notches: tuple[HarmonicNotch, ...] = ()
    static_notches: tuple[tuple[float, float], ...] = ()  # PX4 (centre, bandwidth)
    error_lpf_hz: float = 0.0
    dterm_lpf_hz: float = 0.0
    axis: str = "roll"
    notes: tuple[str, ...] = field(default=(), compare=False)

    def with_rates(self, gyro_rate_hz: float) -> FilterSet:
        """The same filters run at another gyro rate (the rate the log shows)."""
        return replace(self, gyro_rate_hz=float(gyro_rate_hz))

    def gyro_sections(self, throttle: float) -> list[digital.Section]:
        """Biquads at the gyro rate acting on the measured rate (all paths)."""
        fs = self.gyro_rate_hz
        out = [digital.lowpass2p(self.gyro_lpf_hz, fs)]
        for n in self.notches:
            out += n.sections(fs, throttle)
        out += [digital.notch_px4(c, bw, fs) for c, bw in self.static_notches]
        return out

    def loop_sections(self, path: str = "feedback") -> list[digital.Section]:
        """Sections at the loop rate of a path (ArduPilot's FLTE; and FLTD on ``"d"``)."""
        out = []
        if self.autopilot == "ArduPilot":
            out.append(digital.lowpass1(self.error_lpf_hz, self.loop_rate_hz))
            if path == "d":
                out.append(digital.lowpass1(self.dterm_lpf_hz, self.loop_rate_hz))
        return out

    def dterm_gyro_sections(self) -> list[digital.Section]:
        """PX4's angular-acceleration low-pass (gyro rate), on the D path only."""
        if self.autopilot == "PX4":
            return [digital.lowpass2p(self.dterm_lpf_hz, self.gyro_rate_hz)]
        return []

    def response(self, f: np.ndarray, throttle: float, path: str = "feedback") -> np.ndarray:
        """Complex response of a path's filters at ``f`` (Hz) and a throttle."""
        h = digital.response(self.gyro_sections(throttle), f, self.gyro_rate_hz)
        if path == "d":
            h = h * digital.response(self.dterm_gyro_sections(), f, self.gyro_rate_hz)
        return h * digital.response(self.loop_sections(path), f, self.loop_rate_hz)

    def gyro_gain_db(self, f: np.ndarray, throttle: float) -> np.ndarray:
        """Gain (dB) of the gyro-rate filters, what the post-filter gyro log shows."""
        return digital.gain_db(self.gyro_sections(throttle), f, self.gyro_rate_hz)

    def params(self) -> dict[str, float]:
        """The parameters that set these filters."""
        if self.autopilot == "PX4":
            out = {"IMU_GYRO_CUTOFF": self.gyro_lpf_hz, "IMU_DGYRO_CUTOFF": self.dterm_lpf_hz}
            for i, (c, bw) in enumerate(self.static_notches[:2]):
                out[f"IMU_GYRO_NF{i}_FRQ"] = c
                out[f"IMU_GYRO_NF{i}_BW"] = bw
            return out
        ax = _AXIS_ARDUPILOT[self.axis]
        out = {"INS_GYRO_FILTER": self.gyro_lpf_hz, f"ATC_RAT_{ax}_FLTE": self.error_lpf_hz,
               f"ATC_RAT_{ax}_FLTD": self.dterm_lpf_hz}  # fmt: skip
        for n, prefix in zip(self.notches, ("INS_HNTCH_", "INS_HNTC2_"), strict=False):
            out |= n.params(prefix)
        return out


def phase_lags(fset: FilterSet, crossover_hz: float, throttle: float,
               path: str = "feedback") -> dict[str, float]:  # fmt: skip
    """Phase lag (degrees, positive) each filter of a path adds at the crossover.

    Keys: ``"gyro low-pass"``, ``"notch"`` (all harmonic or static notches), ``"error
    filter"`` (FLTE), ``"D-term low-pass"`` (FLTD or IMU_DGYRO_CUTOFF, on ``"d"`` only).
    """
    f = np.array([crossover_hz], dtype=float)
    fs, fl = fset.gyro_rate_hz, fset.loop_rate_hz
    lag = {"gyro low-pass": -digital.phase_deg([digital.lowpass2p(fset.gyro_lpf_hz, fs)], f, fs)[0]}
    notch = fset.gyro_sections(throttle)[1:]
    lag["notch"] = -digital.phase_deg(notch, f, fs)[0] if notch else 0.0
    if fset.autopilot == "ArduPilot":
        lag["error filter"] = -digital.phase_deg([digital.lowpass1(fset.error_lpf_hz, fl)], f, fl)[
            0
        ]
    if path == "d":
        d = fset.dterm_gyro_sections() or [digital.lowpass1(fset.dterm_lpf_hz, fl)]
        rate = fs if fset.autopilot == "PX4" else fl
        lag["D-term low-pass"] = -digital.phase_deg(d, f, rate)[0]
    return {k: float(v) for k, v in lag.items()}


def phase_lag_deg(fset: FilterSet, crossover_hz: float, throttle: float = 0.0,
                  path: str = "feedback") -> float:  # fmt: skip
    """Total phase lag (degrees, positive) the filters of a path add at the crossover.

    The pure function the gain design calls: the phase margin a design at this crossover
    keeps on the vehicle is its margin without filters minus this lag (the P and I terms
    act through ``"feedback"``, the D term through ``"d"``). ``throttle`` places a
    throttle-referenced notch (its lag at the crossover is small unless the crossover is
    near its centre).
    """
    return float(sum(phase_lags(fset, crossover_hz, throttle, path).values()))


def _p(params: Mapping[str, float], name: str, default: float) -> float:
    v = params.get(name)
    return float(default if v is None or not np.isfinite(v) else v)


def from_params(params: Mapping[str, float], autopilot: str, gyro_rate_hz: float,
                axis: str = "roll") -> FilterSet:  # fmt: skip
    """The filters of one axis from a vehicle's parameters (a log's PARM or ULog params).

    ``gyro_rate_hz`` is the rate the gyro filters run at (ArduPilot: the backend rate the
    batch sampler reports; PX4: the sensor rate). Missing parameters take the autopilots'
    defaults (ArduCopter INS_GYRO_FILTER 20 Hz, 400 Hz loop; PX4 IMU_GYRO_CUTOFF 40 Hz,
    IMU_DGYRO_CUTOFF 30 Hz) and are named in ``notes``.
    """
    notes = []
    if autopilot == "PX4":
        for name in ("IMU_GYRO_CUTOFF", "IMU_DGYRO_CUTOFF"):
            if name not in params:
                notes.append(f"{name} not in the log: PX4's default taken")
        static = []
        for i in (0, 1):
            c, bw = _p(params, f"IMU_GYRO_NF{i}_FRQ", 0.0), _p(params, f"IMU_GYRO_NF{i}_BW", 20.0)
            if c > 0:
                static.append((c, bw))
        return FilterSet(
            autopilot="PX4", gyro_rate_hz=gyro_rate_hz,
            loop_rate_hz=_p(params, "IMU_GYRO_RATEMAX", 400.0),
            gyro_lpf_hz=_p(params, "IMU_GYRO_CUTOFF", 40.0), static_notches=tuple(static),
            dterm_lpf_hz=_p(params, "IMU_DGYRO_CUTOFF", 30.0), axis=axis, notes=tuple(notes),
        )  # fmt: skip
    ax = _AXIS_ARDUPILOT[axis]
    for name in ("INS_GYRO_FILTER", "SCHED_LOOP_RATE", f"ATC_RAT_{ax}_FLTD"):
        if name not in params:
            notes.append(f"{name} not in the log: ArduCopter's default taken")
    notches = []
    for prefix in ("INS_HNTCH_", "INS_HNTC2_"):
        if _p(params, f"{prefix}ENABLE", 0.0) <= 0:
            continue
        mode = int(_p(params, f"{prefix}MODE", 1))
        if mode not in (0, 1):
            notes.append(f"{prefix}MODE {mode} ({NOTCH_MODES.get(mode, '?')}): the notch is "
                         f"held at {prefix}FREQ, hexagcs does not follow that source")  # fmt: skip
        notches.append(HarmonicNotch(
            freq_hz=_p(params, f"{prefix}FREQ", 80.0), bandwidth_hz=_p(params, f"{prefix}BW", 40.0),
            attenuation_db=_p(params, f"{prefix}ATT", 40.0),
            harmonics=int(_p(params, f"{prefix}HMNCS", 3)), ref=_p(params, f"{prefix}REF", 0.0),
            mode=mode, min_ratio=_p(params, f"{prefix}FM_RAT", 1.0),
            options=int(_p(params, f"{prefix}OPTS", 0)),
        ))  # fmt: skip
    return FilterSet(
        autopilot="ArduPilot", gyro_rate_hz=gyro_rate_hz,
        loop_rate_hz=_p(params, "SCHED_LOOP_RATE", 400.0),
        gyro_lpf_hz=_p(params, "INS_GYRO_FILTER", 20.0), notches=tuple(notches),
        error_lpf_hz=_p(params, f"ATC_RAT_{ax}_FLTE", 0.0),
        dterm_lpf_hz=_p(params, f"ATC_RAT_{ax}_FLTD", 20.0), axis=axis, notes=tuple(notes),
    )  # fmt: skip
