"""The thrust curve behind the rate plant's gain, fitted from several operating points.

The rate plant's gain (virtual control → angular acceleration) is the slope of the rotors'
thrust at the throttle they run at (on hexa-sitl: 2 k_T Ω ∂Ω/∂V_in ∂V_in/∂δ of (3.22),
(3.33) and (3.37)). ArduCopter and PX4 model that thrust with one curve of the throttle
and the battery:

    T/T_max = (1 − e)·x + e·x²,   x = v·s,   s = (a − a_min)/(1 − a_min),   v = V/V_max

(ArduCopter: e ``MOT_THST_EXPO``, a_min ``MOT_SPIN_MIN``, V_max ``MOT_BAT_VOLT_MAX``;
PX4: e ``THR_MDL_FAC`` with its own idle output as a_min). Its slope in the throttle a is

    ∂T/∂a ∝ g(a, v) = v·((1 − e) + 2e·x)/(1 − a_min)

so the plant gains identified at hover throttles a_i on batteries v_i give e and a_min by
least squares, a common scale c taken out in closed form (:func:`fit_thrust_curve`). A
curve that bends down (a negative e, allowed by ArduCopter from −1) is a propulsion whose
thrust flattens with throttle, as (3.37)'s ESC does.

hexa-sitl's onboard schedule (:mod:`sitl.flight.schedule`) takes a curve one order higher,
since the slope of (3.37) is itself of second order in the PWM and has its minimum inside
the range (at 1777 µs), which a quadratic thrust cannot follow:

    g(a, V) = c·V^n·(1 + c1·d + c2·d²),   d = a − a_ref

fitted the same way (:func:`fit_gain_schedule`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from hexagcs.errors import HexaError

#: The range ArduCopter accepts for MOT_THST_EXPO (its code clamps to it).
EXPO_RANGE = (-1.0, 1.0)
#: The spin-up throttle the fit may put a_min at.
SPIN_RANGE = (0.0, 0.5)


@dataclass(frozen=True)
class ThrustCurve:
    """A fitted curve: expo e, spin-up a_min, full-battery voltage, the fit's scale and
    its relative RMS error over the points."""

    expo: float
    spin_min: float
    v_max: float
    scale: float
    rms_rel: float
    n_points: int

    def slope(self, throttle, volts) -> np.ndarray:
        """c·g(a, v): the plant gain the curve predicts at throttle ``a`` (0..1), ``volts``."""
        return self.scale * curve_slope(throttle, np.asarray(volts) / self.v_max, self.expo,
                                        self.spin_min)  # fmt: skip

    def factor(self, throttle, volts, thr_ref: float, v_ref: float, k_max: float = 2.0):
        """The schedule's k = g(a_ref, v_ref)/g(a, v), limited to [1/k_max, k_max]."""
        k = self.slope(thr_ref, v_ref) / np.maximum(self.slope(throttle, volts), 1e-12)
        return np.clip(k, 1.0 / k_max, k_max)

    def to_dict(self) -> dict:
        return {
            "expo": round(self.expo, 4), "spin_min": round(self.spin_min, 4),
            "v_max": round(self.v_max, 3), "scale": self.scale,
            "rms_rel_pct": round(100.0 * self.rms_rel, 2), "points": self.n_points,
        }  # fmt: skip


def curve_slope(throttle, v, expo: float, spin_min: float) -> np.ndarray:
    """g(a, v) = v·((1 − e) + 2e·v·s) with s = (a − a_min)/(1 − a_min) ≥ 0 (module doc)."""
    s = np.maximum((np.asarray(throttle, dtype=float) - spin_min) / (1.0 - spin_min), 0.0)
    v = np.asarray(v, dtype=float)
    return v * ((1.0 - expo) + 2.0 * expo * v * s)


def fit_thrust_curve(
    throttle: Sequence[float],
    volts: Sequence[float],
    gains: Sequence[float],
    v_max: float | None = None,
    spin_min: float | None = None,
) -> ThrustCurve:
    """Fit e (and a_min unless given) to plant gains identified at several points.

    Parameters
    ----------
    throttle
        Hover throttle of each point, 0..1 of the output range.
    volts
        Battery voltage of each point, V.
    gains
        The plant gain identified there (any unit: only their ratios count).
    v_max
        Voltage of the full battery (default: the highest flown).
    spin_min
        Fix a_min instead of fitting it (needs one point fewer).

    The error is relative (log of the gain ratio), so that every point weighs alike.
    Raises HexaError with fewer than 2 points (3 with a_min free) or gains that are not
    positive and finite.
    """
    a = np.asarray(throttle, dtype=float)
    vv = np.asarray(volts, dtype=float)
    g = np.asarray(gains, dtype=float)
    if not (a.size == vv.size == g.size):
        raise HexaError("thrust curve: throttle, voltage and gain lists differ in length")
    need = 2 if spin_min is not None else 3
    if a.size < need:
        raise HexaError(
            f"thrust curve: {a.size} operating point(s), at least {need} needed "
            "(fly more hover throttles or batteries)"
        )
    if not (np.all(np.isfinite(g)) and np.all(g > 0) and np.all(np.isfinite(a))):
        raise HexaError("thrust curve: the plant gains must be positive and finite")
    if np.ptp(a) < 0.05 and np.ptp(vv) < 0.05 * np.max(vv):
        raise HexaError("thrust curve: the points are one operating point (5 % apart at least)")
    vm = float(v_max) if v_max is not None else float(np.max(vv))
    v = vv / vm

    def residual(z: np.ndarray) -> np.ndarray:
        e = z[0]
        amin = spin_min if spin_min is not None else z[1]
        shape = curve_slope(a, v, e, amin)
        if np.any(shape <= 0):
            return np.full(a.size, 10.0)
        r = np.log(g) - np.log(shape)
        return r - r.mean()  # the scale c in closed form

    lo = [EXPO_RANGE[0]] + ([] if spin_min is not None else [SPIN_RANGE[0]])
    hi = [EXPO_RANGE[1]] + ([] if spin_min is not None else [min(SPIN_RANGE[1], a.min() - 0.01)])
    best = None
    for e0 in (-0.5, 0.0, 0.5):
        z0 = [e0] + ([] if spin_min is not None else [0.0])
        z0 = np.clip(z0, lo, np.maximum(hi, lo))
        hi_ok = np.maximum(hi, np.asarray(lo) + 1e-9)
        res = optimize.least_squares(residual, z0, bounds=(lo, hi_ok))
        if best is None or res.cost < best.cost:
            best = res
    e = float(best.x[0])
    amin = float(spin_min if spin_min is not None else best.x[1])
    shape = curve_slope(a, v, e, amin)
    scale = float(np.exp(np.mean(np.log(g) - np.log(shape))))
    rel = g / (scale * shape) - 1.0
    return ThrustCurve(e, amin, vm, scale, float(np.sqrt(np.mean(rel**2))), int(a.size))


def spread_pct(values: Sequence[float]) -> float:
    """± spread of ``values`` around their middle: 100·(max − min)/(max + min)."""
    x = np.asarray(values, dtype=float)
    return float(100.0 * (x.max() - x.min()) / (x.max() + x.min()))


@dataclass(frozen=True)
class GainSchedule:
    """hexa-sitl's schedule (:mod:`sitl.flight.schedule`) fitted to identified gains."""

    thr_ref: float
    v_ref: float
    c1: float
    c2: float
    vexp: float
    scale: float
    rms_rel: float
    n_points: int

    def gain(self, throttle, volts) -> np.ndarray:
        """c·V^n(1 + c1 d + c2 d²) with V relative to the reference: the plant gain."""
        d = np.asarray(throttle, dtype=float) - self.thr_ref
        v = np.asarray(volts, dtype=float) / self.v_ref
        return self.scale * v**self.vexp * (1.0 + self.c1 * d + self.c2 * d * d)

    def factor(self, throttle, volts, k_max: float = 2.5) -> np.ndarray:
        """What the vehicle multiplies its rate gains by: 1 at the reference point."""
        g = self.gain(throttle, volts) / self.scale
        return np.clip(1.0 / np.maximum(g, 1e-12), 1.0 / k_max, k_max)

    def to_dict(self) -> dict:
        return {
            "thr_ref": round(self.thr_ref, 4), "v_ref": round(self.v_ref, 3),
            "c1": round(self.c1, 4), "c2": round(self.c2, 4), "vexp": round(self.vexp, 3),
            "scale": self.scale, "rms_rel_pct": round(100.0 * self.rms_rel, 2),
            "points": self.n_points,
        }  # fmt: skip


def fit_gain_schedule(
    throttle: Sequence[float],
    volts: Sequence[float],
    gains: Sequence[float],
    thr_ref: float,
    v_ref: float,
) -> GainSchedule:
    """Fit c1, c2 and n of :class:`GainSchedule` (module doc) to identified plant gains.

    With 5 points or more all three are fitted; with 4 n is 1 (thrust in proportion to the
    motor voltage, the battery's share: four points cannot tell the battery's effect from
    the throttle it moves); with 3, c2 is 0 as well. The reference point
    (``thr_ref``, ``v_ref``: where the rate gains were tuned) need not be among them.
    Errors are relative, as in :func:`fit_thrust_curve`. Raises HexaError with fewer than 3
    points, non-positive gains, or points that do not span the throttle.
    """
    a = np.asarray(throttle, dtype=float)
    v = np.asarray(volts, dtype=float) / float(v_ref)
    g = np.asarray(gains, dtype=float)
    if not (a.size == v.size == g.size):
        raise HexaError("gain schedule: throttle, voltage and gain lists differ in length")
    if a.size < 3:
        raise HexaError(f"gain schedule: {a.size} operating point(s), at least 3 needed")
    if not (np.all(np.isfinite(g)) and np.all(g > 0) and np.all(np.isfinite(a))):
        raise HexaError("gain schedule: the plant gains must be positive and finite")
    if np.ptp(a) < 0.05:
        raise HexaError("gain schedule: the points span less than 5 % of throttle")
    d = a - thr_ref
    free_c2 = a.size >= 4
    free_n = np.ptp(v) > 0.02 and a.size >= 5

    def unpack(z: np.ndarray) -> tuple[float, float, float]:
        return float(z[0]), float(z[1]) if free_c2 else 0.0, float(z[-1]) if free_n else 1.0

    def residual(z: np.ndarray) -> np.ndarray:
        c1, c2, n = unpack(z)
        shape = v**n * (1.0 + c1 * d + c2 * d * d)
        if np.any(shape <= 0):
            return np.full(a.size, 10.0)
        r = np.log(g) - np.log(shape)
        return r - r.mean()

    z0 = [0.0] + ([0.0] if free_c2 else []) + ([1.0] if free_n else [])
    res = optimize.least_squares(residual, z0)
    c1, c2, n = unpack(res.x)
    shape = v**n * (1.0 + c1 * d + c2 * d * d)
    scale = float(np.exp(np.mean(np.log(g) - np.log(shape))))
    rel = g / (scale * shape) - 1.0
    return GainSchedule(float(thr_ref), float(v_ref), c1, c2, n, scale,
                        float(np.sqrt(np.mean(rel**2))), int(a.size))  # fmt: skip
