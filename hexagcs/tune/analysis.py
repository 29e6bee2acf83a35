"""Analysis of a designed loop: closed loop (6.3) and step metrics.

Step responses of the designed loop use the Padé closed loop of the design. The stability
margins are in :mod:`hexagcs.tune.margins`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexagcs.tune.dominant_poles import DominantPoleDesign


@dataclass(frozen=True)
class StepMetrics:
    """Rise time 10–90 % (s), overshoot (% of the final value), settling time to 2 % (s)."""

    rise_s: float
    overshoot_pct: float
    settling_s: float
    final: float


def closed_loop(design: DominantPoleDesign) -> control.TransferFunction:
    """Gc(s) of (6.3) from reference to output (Padé approximant of the delay)."""
    return control.tf(design.cl_num, design.cl_den)


def step_horizon(design: DominantPoleDesign) -> float:
    """Simulation length (s): long enough for the dominant poles to settle to far below 2 %.

    The dominant pair decays as e^(−αt); 12/α leaves e^(−12) ≈ 6e-6 of it.
    """
    return 12.0 / design.alpha


def _first_crossing(t: NDArray[np.float64], y: NDArray[np.float64], level: float) -> float:
    """First time y reaches ``level`` (rising), linearly interpolated; inf if never."""
    above = np.flatnonzero(y >= level)
    if above.size == 0:
        return math.inf
    i = int(above[0])
    if i == 0:
        return float(t[0])
    y0, y1 = y[i - 1], y[i]
    return float(t[i - 1] + (t[i] - t[i - 1]) * (level - y0) / (y1 - y0))


def step_metrics(t: ArrayLike, y: ArrayLike, final: float) -> StepMetrics:
    """Step metrics of a sampled response ``y(t)`` that should settle at ``final``.

    Rise time is from 10 % to 90 % of ``final`` (crossings interpolated), overshoot the
    peak above ``final`` in % of it, settling time the first instant after which ``y``
    stays within ±2 % of ``final``. ``final`` is given, not read from the end of ``y``: with
    integral action the output must reach the reference, and a response that has not
    settled within the record gets an infinite settling time.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if final == 0 or not np.all(np.isfinite(y)):
        return StepMetrics(math.inf, math.inf, math.inf, final)
    yn = y / final  # normalised: rising towards 1
    rise = _first_crossing(t, yn, 0.9) - _first_crossing(t, yn, 0.1)
    overshoot = max(0.0, float(np.max(yn)) - 1.0) * 100.0
    outside = np.flatnonzero(np.abs(yn - 1.0) > 0.02)
    if outside.size == 0:
        settling = float(t[0])
    elif outside[-1] == yn.size - 1:
        settling = math.inf
    else:
        settling = float(t[outside[-1] + 1])
    return StepMetrics(
        rise_s=rise if math.isfinite(rise) else math.inf,
        overshoot_pct=overshoot,
        settling_s=settling,
        final=float(final),
    )


def time_grid(duration: float, points: int = 4001) -> NDArray[np.float64]:
    return np.linspace(0.0, duration, points)


def designed_step(
    design: DominantPoleDesign, t: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unit step response of the designed continuous closed loop Gc(s)."""
    t = time_grid(step_horizon(design)) if t is None else np.asarray(t, dtype=float)
    resp = control.step_response(closed_loop(design), timepts=t)
    return np.asarray(resp.time), np.asarray(resp.outputs, dtype=float).ravel()


def designed_step_metrics(design: DominantPoleDesign) -> StepMetrics:
    t, y = designed_step(design)
    return step_metrics(t, y, 1.0)


def intended_step_metrics(lam: complex) -> StepMetrics:
    """Step metrics of the pure second-order system (C.1) with poles λ, λ̄.

    This is what the choice of λ promises; zeros and the other poles make the designed
    closed loop differ from it.
    """
    a, b = -lam.real, abs(lam.imag)
    w2 = a * a + b * b
    sys = control.tf([w2], [1.0, 2 * a, w2])
    t = time_grid(12.0 / a)
    resp = control.step_response(sys, timepts=t)
    return step_metrics(resp.time, np.asarray(resp.outputs).ravel(), 1.0)
