"""A vehicle's gyro and rate-PID filters, and what they cost.

A :class:`FilterSet` holds the filters in the rate feedback path of one axis, as its
autopilot's :class:`~hexagcs.autopilots.base.FilterModel` (``model``) read them from its
parameters (``FilterModel.from_params``; ArduCopter's in
:mod:`hexagcs.autopilots.arducopter.filters`, PX4's in :mod:`hexagcs.autopilots.px4.filters`):

* at the gyro rate: the gyro low-pass (second order), harmonic notches that may follow the
  throttle (:class:`HarmonicNotch`) and static notches;
* at the loop rate: a first-order low-pass on the rate error where the model has one
  (``error_filter``);
* on the D path only: the D-term low-pass, second order at the gyro rate or first order at
  the loop rate, as the model says (``dterm_at_gyro_rate``).

:func:`phase_lag_deg` is the phase the filters add at a crossover frequency (degrees of lag,
positive): the margin the gains lose to them. The P and I terms see the ``"feedback"``
path, the D term the ``"d"`` path (the feedback path and the D-term filter).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from hexagcs.filters import digital

if TYPE_CHECKING:
    from hexagcs.autopilots.filtermodel import FilterModel


@dataclass(frozen=True)
class HarmonicNotch:
    """A harmonic notch: a notch on a fundamental and on its harmonics, the fundamental
    following the throttle or held (ArduPilot's ``HarmonicNotchFilter``).

    Attributes
    ----------
    freq_hz, bandwidth_hz, attenuation_db
        The fundamental at the reference throttle, the bandwidth and the attenuation at the
        centre.
    harmonics
        A bit mask: bit 0 the fundamental, bit 1 the second harmonic…
    ref, mode, min_ratio
        The reference throttle; the source the fundamental follows (0 held, 1 the
        throttle; any other is held at ``freq_hz`` too: hexagcs has no RPM to follow); the
        lowest fraction of ``freq_hz`` the fundamental goes down to.
    options
        Bit 0 double notch, bit 2 update at the loop rate.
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
        """The fundamental for a throttle (the motors' throttle output).

        In throttle mode it follows :func:`~hexagcs.filters.digital.throttle_centre`; in the
        other modes hexagcs has no RPM to follow and holds ``freq_hz`` (the notch's lowest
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


@dataclass(frozen=True)
class FilterSet:
    """The filters in one axis's rate feedback path (see the module docstring).

    Cutoffs of 0 are filters switched off; frequencies in Hz. ``model`` is the autopilot's
    :class:`~hexagcs.autopilots.base.FilterModel`: which filters run at which rate, and the
    parameters that set them.
    """

    model: FilterModel
    gyro_rate_hz: float
    loop_rate_hz: float
    gyro_lpf_hz: float = 0.0
    notches: tuple[HarmonicNotch, ...] = ()
    static_notches: tuple[tuple[float, float], ...] = ()  # (centre, bandwidth)
    error_lpf_hz: float = 0.0
    dterm_lpf_hz: float = 0.0
    axis: str = "roll"
    notes: tuple[str, ...] = field(default=(), compare=False)
    gyro_lpf_order: int = 2  # 1: a first-order gyro low-pass (hexa-sitl's INS_GYRO_FLT_ORD 1)

    @property
    def autopilot(self) -> str:
        """The firmware whose filters these are, as the report names it."""
        return self.model.name

    def with_rates(self, gyro_rate_hz: float) -> FilterSet:
        """The same filters run at another gyro rate (the rate the log shows)."""
        return replace(self, gyro_rate_hz=float(gyro_rate_hz))

    def gyro_lpf_section(self) -> digital.Section:
        """The gyro low-pass as it runs at the gyro rate (second order, or first)."""
        if self.gyro_lpf_order == 1:
            return digital.lowpass1_exact(self.gyro_lpf_hz, self.gyro_rate_hz)
        return digital.lowpass2p(self.gyro_lpf_hz, self.gyro_rate_hz)

    def gyro_sections(self, throttle: float) -> list[digital.Section]:
        """Biquads at the gyro rate acting on the measured rate (all paths)."""
        fs = self.gyro_rate_hz
        out = [self.gyro_lpf_section()]
        for n in self.notches:
            out += n.sections(fs, throttle)
        out += [digital.notch_px4(c, bw, fs) for c, bw in self.static_notches]
        return out

    def loop_sections(self, path: str = "feedback") -> list[digital.Section]:
        """Sections at the loop rate of a path: the error filter; and the D-term low-pass
        on ``"d"`` where it runs at the loop rate."""
        out = []
        if self.model.error_filter:
            out.append(digital.lowpass1(self.error_lpf_hz, self.loop_rate_hz))
        if path == "d" and not self.model.dterm_at_gyro_rate:
            out.append(digital.lowpass1(self.dterm_lpf_hz, self.loop_rate_hz))
        return out

    def dterm_gyro_sections(self) -> list[digital.Section]:
        """The D-term low-pass where it runs at the gyro rate (D path only), else none."""
        if self.model.dterm_at_gyro_rate:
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
        """The parameters that set these filters (their autopilot's names)."""
        return self.model.params(self)


def phase_lags(fset: FilterSet, crossover_hz: float, throttle: float,
               path: str = "feedback") -> dict[str, float]:  # fmt: skip
    """Phase lag (degrees, positive) each filter of a path adds at the crossover.

    Keys: ``"gyro low-pass"``, ``"notch"`` (all harmonic or static notches), ``"error
    filter"`` (where the model has one), ``"D-term low-pass"`` (on ``"d"`` only).
    """
    f = np.array([crossover_hz], dtype=float)
    fs, fl = fset.gyro_rate_hz, fset.loop_rate_hz
    lag = {"gyro low-pass": -digital.phase_deg([fset.gyro_lpf_section()], f, fs)[0]}
    notch = fset.gyro_sections(throttle)[1:]
    lag["notch"] = -digital.phase_deg(notch, f, fs)[0] if notch else 0.0
    if fset.model.error_filter:
        error = [digital.lowpass1(fset.error_lpf_hz, fl)]
        lag["error filter"] = -digital.phase_deg(error, f, fl)[0]
    if path == "d":
        if fset.model.dterm_at_gyro_rate:
            d, rate = fset.dterm_gyro_sections(), fs
        else:
            d, rate = [digital.lowpass1(fset.dterm_lpf_hz, fl)], fl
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
