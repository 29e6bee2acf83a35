"""Stability margins of a designed loop, as designed and as flown.

Margins are read from the loop's frequency response with the exact delay factor
e^(−jωTd) (read as python-control's ``stability_margins`` reads an FRD), so no Padé error
enters them.
The designed loop is the continuous F(s)·G(s) of chapter 6; the loop as flown replaces F by
the discrete controller that flies (hexa-sitl's PID (4.3) by default, any model of
:mod:`hexagcs.tune.controllers`) and adds the zero-order hold of the sampled controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import splev, splrep
from scipy.optimize import brentq

from hexagcs.autopilots.loops import loop_controller
from hexagcs.tune.controllers.base import RateController
from hexagcs.tune.controllers.base import flown_loop_response as controller_loop_response
from hexagcs.tune.dominant_poles import DominantPoleDesign
from hexagcs.tune.plant import Plant

if TYPE_CHECKING:
    from hexagcs.tune.checks import OnboardLoop

__all__ = [
    "Margins",
    "design_margins",
    "flown_loop_response",
    "flown_margins",
    "frequency_grid",
    "loop_response",
    "margins_from_response",
    "margins_from_response_reference",
    "pid_response",
]


@dataclass(frozen=True)
class Margins:
    """Gain margin (dB, inf when the phase never crosses −180°), phase margin (deg, inf
    when |L| never crosses 1) and the frequencies (rad/s, nan when absent) where they are
    read."""

    gm_db: float
    pm_deg: float
    w_phase_cross: float
    w_gain_cross: float


def pid_response(kp: float, ki: float, kd: float, s: ArrayLike) -> NDArray[np.complex128]:
    """F(s) = KP + KI/s + KD·s, the ideal PID of chapter 6."""
    s = np.asarray(s, dtype=complex)
    return kp + ki / s + kd * s


def frequency_grid(design: DominantPoleDesign, points: int = 4000) -> NDArray[np.float64]:
    """Log-spaced ω (rad/s) from well below to well above every pole, zero and λ."""
    mags = [abs(design.lam)]
    mags += [abs(x) for x in np.concatenate([design.poles, design.zeros]) if abs(x) > 0]
    mags += [abs(x) for x in np.roots(design.plant.D) if abs(x) > 0]
    lo = max(min(mags) * 1e-3, 1e-5)
    hi = min(max(mags) * 1e2, 1e6)
    if design.plant.delay > 0:
        hi = max(hi, 100.0 / design.plant.delay)  # resolve the delay's phase roll-off
    return np.geomspace(lo, hi, points)


def margins_from_response(response: NDArray[np.complex128], omega: ArrayLike) -> Margins:
    """Margins of a loop given by its frequency response L(jω) on the grid ``omega``.

    The same reading as python-control's ``stability_margins`` on an FRD
    (:func:`margins_from_response_reference`): L interpolated by cubic splines through the
    grid, its crossings of |L| = 1 and of −180° refined by Brent's method, the margins the
    ones closest to instability. The splines are evaluated over whole arrays at once,
    where python-control's FRD evaluates them point by point and also searches the
    distance to −1, which the margins do not need: a tenth of the time, and the design
    grid reads margins dozens of times per axis.
    """
    omega = np.asarray(omega, dtype=float)
    resp = np.asarray(response, dtype=complex)
    re = splrep(omega, resp.real, k=3, s=0)
    im = splrep(omega, resp.imag, k=3, s=0)

    def at(w):
        return splev(w, re) + 1j * splev(w, im)

    def angle_from_minus_one(w):
        return float(np.angle(-at(w)))

    def gain_over_one(w):
        return float(np.abs(at(w)) - 1.0)

    on_grid = at(omega)
    flips = np.nonzero(np.diff(np.sign(np.angle(-on_grid))))[0]
    flips = flips[np.real(on_grid[flips]) <= 0]
    w180 = np.array([brentq(angle_from_minus_one, omega[i], omega[i + 1]) for i in flips])
    crossings = np.nonzero(np.diff(np.sign(np.abs(on_grid) - 1.0)))[0]
    wc = np.array([brentq(gain_over_one, omega[i], omega[i + 1]) for i in crossings])
    gm, wpc = math.inf, math.nan
    if w180.size:
        with np.errstate(divide="ignore"):
            gms = 1.0 / np.abs(at(w180))
        if not np.isinf(gms).all():
            with np.errstate(divide="ignore"):
                i = int(np.argmin(np.abs(np.log(gms))))
            gm, wpc = float(gms[i]), float(w180[i])
    pm, wgc = math.inf, math.nan
    if wc.size:
        pms = np.remainder(np.angle(at(wc), deg=True), 360.0) - 180.0
        i = int(np.argmin(np.abs(pms)))
        pm, wgc = float(pms[i]), float(wc[i])
    return _margins(gm, pm, wpc, wgc)


def margins_from_response_reference(response: NDArray[np.complex128], omega: ArrayLike) -> Margins:
    """:func:`margins_from_response` by python-control's ``stability_margins`` itself: the
    reference the tests hold the fast reading to."""
    omega = np.asarray(omega, dtype=float)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(response, omega))
    return _margins(gm, pm, wpc, wgc)


def _margins(gm: float, pm: float, wpc: float, wgc: float) -> Margins:
    gm_db = math.inf if not np.isfinite(gm) else 20.0 * math.log10(gm) if gm > 0 else -math.inf
    return Margins(
        gm_db=float(gm_db),
        pm_deg=float(pm) if np.isfinite(pm) else math.inf,
        w_phase_cross=float(wpc),
        w_gain_cross=float(wgc),
    )


def loop_response(design: DominantPoleDesign, omega: ArrayLike) -> NDArray[np.complex128]:
    """L(jω) = F(jω)·G(jω) of the designed loop, exact delay."""
    s = 1j * np.asarray(omega, dtype=float)
    return pid_response(design.kp, design.ki, design.kd, s) * design.plant(s)


def design_margins(design: DominantPoleDesign) -> Margins:
    """Gain and phase margin of the designed continuous loop F·G."""
    omega = frequency_grid(design)
    return margins_from_response(loop_response(design, omega), omega)


def flown_loop_response(
    design: DominantPoleDesign,
    loop: OnboardLoop,
    omega: ArrayLike,
    controller: RateController | None = None,
    plant: Plant | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """The loop as flown, C[e^(jωTs)] · ZOH(jω) · G(jω) with the exact delay.

    ``controller`` is the discrete controller that flies (default: the loop's own with the
    design's gains, :func:`hexagcs.autopilots.loops.loop_controller`), ``plant`` the
    identified plant (default: the design's). The sampled loop is represented by its fundamental: the
    zero-order hold contributes (1 − e^(−jωTs))/(jωTs), i.e. about half a sample of delay,
    and aliasing is neglected, which holds while the plant rolls off below the Nyquist
    frequency π/Ts. Frequencies at or above π/Ts are dropped; returns the kept ω and the
    response there (:func:`hexagcs.tune.controllers.flown_loop_response`).
    """
    ctl = controller or loop_controller(loop, design.kp, design.ki, design.kd)
    return controller_loop_response(plant or design.plant, ctl, omega)


def flown_margins(
    design: DominantPoleDesign,
    loop: OnboardLoop,
    controller: RateController | None = None,
    plant: Plant | None = None,
) -> Margins:
    """Margins of the loop as flown (see :func:`flown_loop_response`)."""
    omega, resp = flown_loop_response(design, loop, frequency_grid(design), controller, plant)
    return margins_from_response(resp, omega)
