"""The D term's noise traded against the margin and the rise, in the joint filter and gain
design (:func:`hexagcs.filters.joint.design`).

The D term of the rate PID (4.5) is KD times the derivative of the filtered gyro; in hover
its output above the vehicle's own motion is noise that reaches the motors. Its RMS is
predicted from the measured pre-filter gyro through the gyro low-pass, the notch, the
D-term low-pass and KD (:func:`hexagcs.filters.dterm.noise.dterm_noise`), with the gyro
reshaped by the change of the loop's sensitivity from the gains it was flown with to the
design's (:func:`hexagcs.filters.dterm.sensitivity.sensitivity_change`: the D term's
noise in hover is mostly the loop's own motion near its resonance), times KD: each filter
set's D term per unit of KD is computed once, reshaped per design.

The designs traded are, per D-term low-pass cutoff and dominance factor m, the pole pairs of
the loop model's grid around the one the axis was designed with (dominant pole placement,
chapter 6): a lower cutoff or a slower pair both make the D term quieter, the first by its
filter, the second by a smaller KD, and both cost rise. :func:`choose` keeps, of the designs
with :data:`PM_FLOOR_DEG` of phase margin as flown (the filters' change in the loop) and a
flown step within the checks' tolerance, those whose rise is within :data:`RISE_KEEP` of
the design on the current filters' (what the tune flies without designing the filters; the
vehicle's current gains' where that is not known) and whose D term is at most
:data:`NOISE_TARGET` of the current gains and filters' (measured in the same flight's
hover), the quietest; where that rise is faster than any such design can fly, the quietest
within :data:`RISE_KEEP` of the fastest. Where no design is that quiet, the axis keeps the design the screening of
the filters chose, and says why.

Everything here is pure.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: The D term's noise wanted, as a share of the vehicle's current gains and filters'.
NOISE_TARGET = 0.5
#: A design's flown rise may be this many times the current gains' (on the same model).
RISE_KEEP = 1.1
#: Least phase margin (degrees) as flown, with the filters in the loop, of a traded design.
PM_FLOOR_DEG = 45.0
#: Dominance factors tried (the grid design's first: a smaller m is tried there only when
#: no pair of the grid has a feasible design).
M_TRADE = (3.0,)
#: Pole pairs tried: those of the grid within this share of the first design's |λ|.
OMEGA_SPAN = (0.6, 1.25)
#: KP along each pole pair's root locus (multiples of the smallest of the −mα rule, where
#: the loop model tries the locus): a larger KP at one pair moves the other poles and the
#: PID's zeros, and with them KD and the loop's resonance. On ArduCopter's SITL hexarotor
#: behind a 15 Hz gyro low-pass the designs at the smallest KP rose no faster than 24 ms.
TRADE_KP_STEPS = (1.0, 1.35, 1.7, 2.25, 3.0)
#: Extra D-term low-pass cutoffs (Hz) tried beside the screening's. The lowest cost D's
#: lead at the crossover (their lag is in each design's flown loop and step); on
#: ArduCopter's SITL hexarotor 5 and 7.5 Hz were the quietest designs at 21-23 ms of rise.
LOW_FLTD_HZ = (5.0, 7.5, 10.0, 15.0)


@dataclass(frozen=True)
class Option:
    """One design of one axis: its D-term low-pass, pole pair, gains and what it flies.

    ``noise``: the D term's RMS in hover predicted for it (the rate controller's output);
    ``rise_s``/``overshoot_pct``: its flown step on the identified model with the filters'
    lag (NaN until flown); ``pm_deg``: its phase margin as flown with the filters' exact
    response in the loop.
    """

    dterm_lpf_hz: float | None
    lam: complex
    m: float
    kp: float
    ki: float
    kd: float
    pm_deg: float
    noise: float | None
    rise_s: float = math.nan
    overshoot_pct: float = math.nan
    tolerant: bool = True
    kp_step: float = 1.0

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["lam"] = [self.lam.real, self.lam.imag]
        return d


@dataclass(frozen=True)
class Reference:
    """The vehicle's current gains and filters on one axis: the D term's noise measured in
    the campaign's hover (``measured``; None where the log has no post-filter gyro) and
    predicted from its pre-filter gyro (``predicted``), and the rise a traded design keeps
    (``rise_s``, of ``rise_of``: the design on the current filters, or the current gains'
    where that is not known; NaN where neither is); ``gains_rise_s`` the current gains'
    flown rise on the identified model (NaN where the controller is not modelled)."""

    kd: float | None
    measured: float | None
    predicted: float | None
    rise_s: float
    rise_of: str = "the current gains"
    gains_rise_s: float = math.nan

    @property
    def noise(self) -> float | None:
        """The noise the target is a share of: the measured one, else the predicted."""
        return self.measured if self.measured is not None else self.predicted

    @property
    def noise_target(self) -> float | None:
        n = self.noise
        return None if n is None else NOISE_TARGET * n

    @property
    def rise_limit_s(self) -> float:
        return RISE_KEEP * self.rise_s if math.isfinite(self.rise_s) else math.inf


def pairs_near(grid: Iterable[float], omega: float) -> list[float]:
    """The grid's natural frequencies within :data:`OMEGA_SPAN` of ``omega``, fastest first."""
    lo, hi = OMEGA_SPAN[0] * omega, OMEGA_SPAN[1] * omega
    return sorted((w for w in grid if lo <= w <= hi), reverse=True)


def choose(options: Sequence[Option], ref: Reference, fly: Callable[[Option], Option],
           overshoot_max: float = math.inf) -> tuple[Option | None, str]:  # fmt: skip
    """The quietest of the designs that keep :data:`PM_FLOOR_DEG`, the flown step (within
    the checks' tolerance, at most ``overshoot_max`` %) and a D term of at most
    :data:`NOISE_TARGET` of ``ref``'s, whose rise keeps that of ``ref``'s gains (within
    :data:`RISE_KEEP`); where none of them does, whose rise is within :data:`RISE_KEEP`
    of the fastest of them (the current gains then rise faster than any design with the
    new filters can). None, and why, when no design is that quiet.

    ``fly`` gives an option its flown step (``rise_s``, ``overshoot_pct``, ``tolerant``).
    """
    target = ref.noise_target
    if target is None:
        return None, "the D term's noise of the current gains is not known"
    quiet = [o for o in options
             if o.noise is not None and o.noise <= target and o.pm_deg >= PM_FLOOR_DEG]  # fmt: skip
    if not quiet:
        return None, (f"no design with {PM_FLOOR_DEG:g}° of phase margin has a D term within "
                      f"{NOISE_TARGET:g}x of the current gains' ({target / NOISE_TARGET:.3g})")  # fmt: skip
    # flown quietest first: the first that keeps the rise is the pick, and the rest need
    # not be flown
    flown = []
    for o in sorted(quiet, key=lambda o: o.noise):
        f = fly(o)
        if f.tolerant and math.isfinite(f.rise_s) and not f.overshoot_pct > overshoot_max:
            flown.append(f)
            if f.rise_s <= ref.rise_limit_s:
                break
    if not flown:
        return None, (f"no design with {PM_FLOOR_DEG:g}° of phase margin and a D term within "
                      f"{NOISE_TARGET:g}x of the current gains' flies its step as designed")  # fmt: skip
    fastest = min(f.rise_s for f in flown)
    keep = [f for f in flown if f.rise_s <= ref.rise_limit_s]
    if keep:
        of = f"within {RISE_KEEP:g}x of {ref.rise_of}' ({ref.rise_s * 1e3:.1f} ms)"
    else:
        keep = [f for f in flown if f.rise_s <= RISE_KEEP * fastest]
        of = (f"within {RISE_KEEP:g}x of the fastest such design's ({fastest * 1e3:.1f} ms; "
              f"{ref.rise_of}: {ref.rise_s * 1e3:.1f} ms)")  # fmt: skip
    pick = min(keep, key=lambda o: (o.noise, o.rise_s))
    return pick, (
        f"the quietest D term ({pick.noise:.3g}, {pick.noise / ref.noise:.2f}x the current "
        f"gains') of the designs with {PM_FLOOR_DEG:g}° of phase margin whose flown rise "
        f"({pick.rise_s * 1e3:.1f} ms) is {of}"
    )


def rank_lpf(
    per_lpf: Mapping[float, Mapping[str, Option | None]],
    refs: Mapping[str, Reference] | None = None,
) -> float:
    """The gyro low-pass (one for every axis) whose axes have the most traded designs that
    keep the rise of ``refs`` (a pick within :data:`RISE_KEEP` of the fastest quiet design
    only counts after those), then the most traded designs; of equals the quietest (the sum
    over the axes of each pick's D term against ``refs``'s noise, where known), then the
    highest cutoff (the least lag on P and I)."""
    refs = refs or {}

    def keeps(ax: str, o: Option | None) -> bool:
        ref = refs.get(ax)
        return o is not None and (ref is None or o.rise_s <= ref.rise_limit_s)

    def quiet(f: float) -> float:
        total = 0.0
        for ax, o in per_lpf[f].items():
            ref = refs.get(ax)
            if o is not None and o.noise is not None and ref is not None and ref.noise:
                total += o.noise / ref.noise
        return total

    def key(f: float) -> tuple:
        picks = per_lpf[f]
        return (sum(keeps(ax, o) for ax, o in picks.items()),
                sum(o is not None for o in picks.values()), -quiet(f), f)  # fmt: skip

    return max(per_lpf, key=key)


@dataclass
class Candidates:
    """An axis's designs (:class:`Option`) with what flies them: ``flying[i]`` is the
    (design, controller) of ``options[i]``; ``plant`` the identified model with the filters'
    lag at the crossover added to its delay (what the flown step is simulated on)."""

    options: list[Option]
    flying: list[tuple[Any, Any]]
    plant: Any
    loop: Any

    def fly(self, o: Option) -> Option:
        """``o`` with its flown step (rise, overshoot, within the checks' tolerance)."""
        from dataclasses import replace

        from hexagcs.tune.analysis import designed_step, step_horizon, step_metrics
        from hexagcs.tune.controllers.base import simulate_step
        from hexagcs.tune.design import STEP_TOLERANCE

        d, ctl = self.flying[self.options.index(o)]
        t, y, _ = simulate_step(self.plant, ctl, self.loop.step, step_horizon(d),
                                self.loop.sim_rate_hz)  # fmt: skip
        if not np.all(np.isfinite(y)):
            return replace(o, rise_s=math.inf, overshoot_pct=math.inf, tolerant=False)
        flown = step_metrics(t, y / self.loop.step, 1.0)
        designed = step_metrics(t, designed_step(d, t)[1], 1.0)
        return replace(o, rise_s=flown.rise_s, overshoot_pct=flown.overshoot_pct,
                       tolerant=abs(flown.overshoot_pct - designed.overshoot_pct) <= STEP_TOLERANCE)  # fmt: skip


def axis_candidates(axis: str, plant: Any, shifted: Any, ratio_of: Callable, loop: Any,
                    how: Mapping[str, Any], lam0: complex,
                    noise_per_kd: Mapping[float | None, Callable[[Any], float | None] | None],
                    ) -> Candidates:  # fmt: skip
    """The designs of one axis to trade: per D-term low-pass cutoff of ``noise_per_kd``
    (the D term's noise per unit of KD with that cutoff and the trial's gyro filters, of
    the controller flying the design: its loop shapes the gyro in hover,
    :func:`hexagcs.filters.dterm.sensitivity.sensitivity_change`; a cutoff of None: the
    loop model's own choice) and per m of :data:`M_TRADE`, the grid's pole pairs near
    ``lam0`` (:func:`pairs_near`) with gains the vehicle accepts, each with its phase margin
    as flown on ``plant`` with the filters' change ``ratio_of(omega)`` in the loop and its
    predicted noise. ``shifted``: ``plant`` with the filters' lag as a delay (the step's)."""
    from hexagcs.autopilots.loops import loop_model
    from hexagcs.tune.controllers.base import flown_loop_response
    from hexagcs.tune.design import LOCUS_POINTS
    from hexagcs.tune.margins import frequency_grid, margins_from_response

    autopilot = how.get("autopilot")
    model = loop_model(autopilot or loop.autopilot)
    near = pairs_near(model.omega_grid, abs(lam0))
    steps = [k for k in TRADE_KP_STEPS if k == 1.0 or len(model.kp_steps) > 1]
    out = Candidates([], [], shifted, loop)
    if not near:
        return out
    for fd, per_kd in noise_per_kd.items():
        settings = dict(how.get("settings") or {})
        if fd is not None:
            settings.update(fltd_hz=fd, fltd_fixed=1.0)
        choices = model.settings_choices(settings, loop.rate_hz, axis)[:1]
        target = model.design_plant(shifted, axis, settings.get("flte_hz"))
        for m in M_TRADE:
            for w0 in near:
                for dk, k in _pair_locus(target, w0, m, steps):
                    omega = frequency_grid(dk, LOCUS_POINTS)
                    for ck in _controllers(dk, model, axis, loop, choices):
                        om, resp = flown_loop_response(plant, ck, omega)
                        pm = margins_from_response(resp * ratio_of(om), om).pm_deg
                        if not math.isfinite(pm):
                            continue
                        unit = None if per_kd is None else per_kd(ck)
                        noise = None if unit is None else abs(dk.kd) * unit
                        out.options.append(Option(fd, complex(dk.lam), m, dk.kp, dk.ki, dk.kd,
                                                  pm, noise, kp_step=k))  # fmt: skip
                        out.flying.append((dk, ck))
    return out


def _pair_locus(target: Any, w0: float, m: float, steps: Sequence[float]):
    """(design, KP step) at the pole pairs of natural frequency ``w0`` (each damping of the
    grid) for each KP of ``steps`` times the −mα rule's smallest along the pair's root
    locus, those the sign gate and the rule pass: the smallest KP's design itself need not
    pass (its D is often negative behind a gyro filter, where a larger KP's is not)."""
    from hexagcs.errors import HexaError
    from hexagcs.tune.design import ZETAS, design

    for zeta in ZETAS:
        lam = complex(-zeta * w0, w0 * math.sqrt(1 - zeta**2))
        try:
            d0 = design(target, lam, m)
        except (HexaError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            continue
        for k in steps:
            if k == 1.0:
                dk = d0
            else:
                try:
                    dk = design(target, lam, m, kp=k * d0.kp, order=d0.pade_order)
                except (HexaError, ValueError, ArithmeticError, np.linalg.LinAlgError):
                    continue
            ok = all(math.isfinite(x) for x in (dk.kp, dk.ki, dk.kd)) and dk.kp > 0
            if ok and dk.kd >= 0.0 and (k == 1.0 or dk.abscissa < dk.boundary):
                yield dk, k


def _controllers(d: Any, model: Any, axis: str, loop: Any, choices: list):
    """The controllers that fly ``d`` with gains the vehicle accepts (the loop's default
    one where the loop model has no controller of its own settings)."""
    got = False
    for ck in model.grid_controllers(d, axis, loop, choices):
        got = True
        yield ck if ck is not None else model.loop_controller(d.kp, d.ki, d.kd, loop)
    if not got and not choices:
        yield model.loop_controller(d.kp, d.ki, d.kd, loop)


def current_rise(plant: Any, controller: Any, loop: Any, horizon_s: float = 2.0) -> float:
    """The flown rise (s) of the vehicle's current controller on ``plant`` (NaN without a
    controller or where its step does not reach 90 %)."""
    from hexagcs.tune.analysis import step_metrics
    from hexagcs.tune.controllers.base import simulate_step

    if controller is None:
        return math.nan
    t, y, _ = simulate_step(plant, controller, loop.step, horizon_s, loop.sim_rate_hz)
    if not np.all(np.isfinite(y)):
        return math.nan
    r = step_metrics(t, y / loop.step, 1.0).rise_s
    return float(r) if math.isfinite(r) else math.nan
