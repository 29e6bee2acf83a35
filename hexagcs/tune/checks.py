"""Reality checks of a design before it is uploaded.

The design of chapter 6 assumes a continuous PID with a perfect derivative. The vehicle
flies the discrete PID of (4.3)–(4.5): Euler backward at the loop rate, a filtered
derivative with time constant Tf = KD·µ, output and integrator limits, and the propulsion
delay. :func:`simulate_onboard` flies a reference step through that controller against the
plant (ZOH-discretised at a fine rate, delay in whole fine steps) and :func:`check` compares
it with the designed continuous step and reads the margins of both loops.

Warnings (thresholds in :class:`Thresholds`) are issued when

* the phase margin of the designed or of the flown loop is below ``pm_min_deg`` (30°);
* the gain margin of either is below ``gm_min_db`` (6 dB) and above 0 dB (a negative
  margin around an unstable or integrating plant is a lower gain limit every stabilising
  loop has: it goes to :attr:`CheckReport.notes` as a fact; see :func:`gain_margin_message`);
* the flown overshoot differs from the designed one by more than ``overshoot_diff_pct``
  percentage points (10), or the flown rise time is more than ``rise_ratio`` (1.5) times
  longer or shorter than the designed one, or the flown step does not settle;
* a closed-loop zero lies within ``zero_distance`` · α of λ or λ̄ (factor 1: a zero closer
  to the dominant pole than that pole is to the imaginary axis reshapes the step);
* the step drives the controller output into its limit, or the vehicle's declared range of
  a parameter refuses a gain (e.g. a negative KI).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hexagcs.autopilots.hexa_sitl.controller import HexaSitlLoop
from hexagcs.autopilots.loops import loop_controller, loop_model
from hexagcs.errors import RefusedError
from hexagcs.tune.analysis import (
    StepMetrics,
    designed_step,
    intended_step_metrics,
    step_horizon,
    step_metrics,
)
from hexagcs.tune.controllers import base as controllers
from hexagcs.tune.dominant_poles import DominantPoleDesign
from hexagcs.tune.margins import Margins, design_margins, flown_margins
from hexagcs.tune.plant import Plant


@dataclass(frozen=True)
class OnboardLoop:
    """How the rate loop flies.

    Attributes
    ----------
    rate_hz : float
        Controller rate (``SCHED_LOOP_HZ``); the thesis's autopilot ran at about 60 Hz.
    out_max : float
        Output limit ±% (``ATC_OUT_MAX``).
    imax : float
        Integrator limit ±% (``ATC_RAT_X_IMAX``; the vehicle's default is 20 %).
    tf : float
        Derivative filter time constant Tf = KD·µ in seconds, (4.2).
    spw : float
        Set-point weight of the derivative: 1 differentiates the error, 0 the measurement.
    spp : float
        Set-point weight of the proportional term: P acts on spp·r − y (1: the error).
    step : float
        Reference step amplitude in rad/s (the thesis stepped 20°/s); matters only once
        the output limit is reached.
    sim_rate_hz : float
        Rate at which the plant is discretised (ZOH) between controller samples.
    autopilot : str
        Key of the loop model (:func:`hexagcs.autopilots.loops.loop_model`) whose
        controller flies the gains. The defaults are the thesis's loop, which hexa-sitl
        flies; a vehicle's own comes from its profile (``Profile.tuning_loop``).
    """

    rate_hz: float = 60.0
    out_max: float = 100.0
    imax: float = 20.0
    tf: float = 2.0 / 60.0
    spw: float = 1.0
    spp: float = 1.0
    step: float = math.radians(20.0)
    sim_rate_hz: float = 1200.0
    autopilot: str = HexaSitlLoop.key


@dataclass(frozen=True)
class Thresholds:
    """Limits beyond which :func:`check` warns; see the module docstring."""

    pm_min_deg: float = 30.0
    gm_min_db: float = 6.0
    overshoot_diff_pct: float = 10.0
    rise_ratio: float = 1.5
    zero_distance: float = 1.0


@dataclass(frozen=True)
class CheckReport:
    """Outcome of :func:`check`; ``t``, ``y_designed`` and ``y_flown`` (normalised by the
    step) are kept for plotting."""

    designed_margins: Margins
    flown_margins: Margins
    intended_step: StepMetrics
    designed_step: StepMetrics
    flown_step: StepMetrics
    saturated_s: float
    warnings: tuple[str, ...]
    t: NDArray[np.float64] = field(repr=False)
    y_designed: NDArray[np.float64] = field(repr=False)
    y_flown: NDArray[np.float64] = field(repr=False)
    notes: tuple[str, ...] = ()


def _slow_poles(plant: Plant) -> tuple[np.ndarray, bool]:
    """The plant's right-half-plane poles, and whether it integrates (a pole at s = 0)."""
    p = np.roots(np.asarray(plant.den, dtype=float))
    scale = max(1.0, float(np.max(np.abs(p)))) if p.size else 1.0
    rhp = p[p.real > 1e-9 * scale]
    return rhp, bool(np.any(np.abs(p) <= 1e-9 * scale))


def gain_margin_message(
    mg: Margins, label: str, gm_min_db: float, plant: Plant, stable: bool
) -> tuple[str, bool]:  # fmt: skip
    """What a gain margin below ``gm_min_db`` means for this plant, and whether it is the
    expected fact rather than a problem ("" when the margin is large enough).

    A negative margin is a lower gain limit: the loop is stable with these gains and turns
    unstable if they are lowered by that much (the phase crosses −180° where |L| > 1).
    Around a plant with an unstable pole (hexa-sitl's roll and pitch: blade flapping makes
    a slow unstable pendulum pair) or an integrator behind lags, every stabilising loop is
    so: (6.14) was. That is said as a fact, with the factor, not as an alarm. A positive
    margin under ``gm_min_db`` is an upper limit close by: a real warning.
    """
    gm = mg.gm_db
    if not gm < gm_min_db:
        return "", False
    if gm < 0 and stable:
        rhp, integrating = _slow_poles(plant)
        factor = 10 ** (gm / 20.0)
        if rhp.size:
            parts = sorted({f"{z.real:.3g}±{abs(z.imag):.3g}j" if abs(z.imag) > 1e-9
                            else f"{z.real:.3g}" for z in rhp})  # fmt: skip
            many = rhp.size > 1
            why = (f"the plant's unstable pole{'s' if many else ''} ({', '.join(parts)} rad/s) "
                   + ("make" if many else "makes"))  # fmt: skip
        elif integrating:
            why = "the plant's integrator behind its lags makes"
        else:
            why = ""
        if why:
            return (
                f"gain margin {gm:.1f} dB ({label}) is a lower gain limit, as {why} "
                f"every stabilising loop: stable with these gains, unstable below "
                f"{factor:.2g} times them; raising them is limited by the phase margin "
                f"({mg.pm_deg:.0f}°), not by this: nothing to change for the flight",
                True,
            )
        return (
            f"gain margin {gm:.1f} dB ({label}): the loop turns unstable if its gains are "
            f"lowered below {factor:.2g} times these, though the plant is stable: check the "
            "model (a spurious slow pole?) before flying",
            False,
        )
    if gm < 0:
        return f"gain margin {gm:.1f} dB ({label}) and the closed loop is unstable", False
    return (
        f"gain margin {gm:.1f} dB < {gm_min_db:g} dB ({label}): raising the gains by "
        f"{gm:.1f} dB makes the loop unstable; choose a slower dominant pole pair (smaller "
        "|λ|) or fly these with care",
        False,
    )


def simulate_onboard(
    plant: Plant, kp: float, ki: float, kd: float, loop: OnboardLoop, duration: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Fly a reference step of ``loop.step`` rad/s through the onboard PID (4.5).

    The controller is the vehicle's :func:`sitl.flight.pid.pid_update`, run every
    Ts = 1/rate_hz: u = KP·ep + KI·Ts·Σe + KD·d, d[k] = Tf/(Tf+Ts)·d[k−1] +
    (ed[k] − ed[k−1])/(Tf+Ts) with ed = spw·r − y and ep = spp·r − y, the integral term clamped to ±imax
    (and not integrated further into a saturated output), u clamped to ±out_max. The plant
    runs at the fine rate with the delay rounded to whole fine steps
    (:func:`hexagcs.tune.controllers.simulate_step`). The reference steps at t = 0 from
    rest, so the derivative kick of the step is included as it would be flown.

    Returns
    -------
    t, y, u : ndarray
        Fine time grid (s), plant output (rad/s) and plant input after the delay (%).
    """
    pid = loop_controller(loop, kp, ki, kd)
    return controllers.simulate_step(plant, pid, loop.step, duration, loop.sim_rate_hz)


def _controller(
    design: DominantPoleDesign, loop: OnboardLoop, controller: controllers.RateController | None
) -> controllers.RateController:
    return controller or loop_controller(loop, design.kp, design.ki, design.kd)


def _fly(
    design: DominantPoleDesign,
    loop: OnboardLoop,
    controller: controllers.RateController | None,
    plant: Plant | None,
    duration: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    return controllers.simulate_step(
        plant or design.plant,
        _controller(design, loop, controller),
        loop.step,
        duration,
        loop.sim_rate_hz,
    )


def step_overshoots(
    design: DominantPoleDesign,
    loop: OnboardLoop,
    controller: controllers.RateController | None = None,
    plant: Plant | None = None,
) -> tuple[float, float]:
    """Overshoot (%) of the designed step and of the step as flown (``simulate_onboard``).

    The time-domain half of :func:`check`, without the margins: cheap enough to screen
    several candidate designs. ``controller`` and ``plant`` as in :func:`check`.
    """
    duration = step_horizon(design)
    t, y, _ = _fly(design, loop, controller, plant, duration)
    _, y_designed = designed_step(design, t)
    ds = step_metrics(t, y_designed, 1.0)
    fs = step_metrics(t, y / loop.step, 1.0)
    return ds.overshoot_pct, fs.overshoot_pct


def check(
    design: DominantPoleDesign,
    loop: OnboardLoop,
    thresholds: Thresholds | None = None,
    axis: str = "roll",
    *,
    controller: controllers.RateController | None = None,
    plant: Plant | None = None,
) -> CheckReport:
    """Compare the design with the loop as it will fly; collect warnings.

    ``loop`` is the rate loop as the vehicle flies it (its profile's
    ``Profile.tuning_loop``). ``axis`` names the parameters whose declared ranges the gains
    are checked against. ``controller`` is the discrete controller that flies the design
    (default: the loop's own, :func:`hexagcs.autopilots.loops.loop_controller`; given,
    ``loop`` only gives the step and the simulation rate) and ``plant`` the identified plant it flies against, when the design was made
    for another (e.g. with an autopilot's error filter in series; default the design's).
    """
    th = thresholds or Thresholds()
    ctl = _controller(design, loop, controller)
    duration = step_horizon(design)
    t, y, u = _fly(design, loop, ctl, plant, duration)
    y_flown = y / loop.step
    _, y_designed = designed_step(design, t)
    dm = design_margins(design)
    fm = flown_margins(design, loop, ctl, plant)
    ds = step_metrics(t, y_designed, 1.0)
    fs = step_metrics(t, y_flown, 1.0)
    h = t[1] - t[0] if t.size > 1 else 0.0
    saturated = float(np.sum(np.abs(u) >= ctl.out_max * (1 - 1e-9)) * h)

    warn: list[str] = []
    notes: list[str] = []
    stable = not np.any(design.poles.real >= 0)
    for label, mg in (("designed loop", dm), (f"as flown at {ctl.rate_hz:g} Hz", fm)):
        if mg.pm_deg < th.pm_min_deg:
            warn.append(
                f"phase margin {mg.pm_deg:.1f}° < {th.pm_min_deg:g}° ({label}): the step "
                "will ring; choose a slower dominant pole pair (smaller |λ|) or a larger ζ"
            )
        text, expected = gain_margin_message(mg, label, th.gm_min_db, plant or design.plant,
                                             stable)  # fmt: skip
        if text:
            (notes if expected else warn).append(text)
    if not math.isfinite(fs.settling_s):
        warn.append(f"flown step does not settle within 2 % in {duration:.3g} s")
    if math.isfinite(fs.overshoot_pct) and math.isfinite(ds.overshoot_pct):
        if abs(fs.overshoot_pct - ds.overshoot_pct) > th.overshoot_diff_pct:
            warn.append(
                f"flown overshoot {fs.overshoot_pct:.1f} % vs designed {ds.overshoot_pct:.1f} %"
                f" (differ by more than {th.overshoot_diff_pct:g} points)"
            )
    if math.isfinite(fs.rise_s) and ds.rise_s > 0:
        ratio = fs.rise_s / ds.rise_s
        if ratio > th.rise_ratio or ratio < 1.0 / th.rise_ratio:
            warn.append(
                f"flown rise time {fs.rise_s:.3g} s vs designed {ds.rise_s:.3g} s "
                f"(ratio {ratio:.2f}, limit {th.rise_ratio:g})"
            )
    limit = th.zero_distance * design.alpha
    for z, dist in design.nearest_zeros:
        if dist < limit:
            warn.append(
                f"zero at {z.real:.4g}{z.imag:+.4g}j is {dist:.3g} from the dominant pole "
                f"(< {limit:.3g}): the step will differ from the one λ promises (the "
                "designed step above says how); a pole pair farther from it, or another "
                "model, moves it away"
            )
    if saturated > 0:
        warn.append(
            f"a {math.degrees(loop.step):.3g}°/s step holds the output at its "
            f"±{ctl.out_max:g}{loop_model(ctl.autopilot).output_unit} "
            f"limit for {saturated:.3g} s: steps that large fly slower than designed and "
            "overshoot more; smaller ones fly as designed (a slower pole pair needs less "
            "of the output)"
        )
    warn.extend(f"the vehicle would refuse {r}" for r in ctl.refusals(axis))
    if np.any(design.poles.real >= 0):
        warn.append("the designed closed loop has poles in the right half plane")
    return CheckReport(
        designed_margins=dm,
        flown_margins=fm,
        intended_step=intended_step_metrics(design.lam),
        designed_step=ds,
        flown_step=fs,
        saturated_s=saturated,
        warnings=tuple(warn),
        notes=tuple(notes),
        t=t,
        y_designed=y_designed,
        y_flown=y_flown,
    )


def enforce(report: CheckReport, strict: bool) -> None:
    """With ``strict``, refuse a design that drew warnings.

    Raises
    ------
    RefusedError
        When ``strict`` and the report has warnings.
    """
    if strict and report.warnings:
        n = len(report.warnings)
        raise RefusedError(
            f"design refused (--strict): {n} warning{'s' if n > 1 else ''}: "
            + "; ".join(report.warnings)
        )
