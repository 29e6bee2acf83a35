"""The outer loop of the cascade in the tuning flow: the angle P designed on the closed rate
loop the rate stage designed, checked, uploaded with the rate gains and flown.

After the rate gains of an axis are designed (:mod:`hexagcs.tune.pipeline`), its closed
rate loop as it will fly is known: the discrete controller the gains give
(``AxisTune.controller``, the vehicle's own form with its filters) against the identified
plant G(s)·e^(−Td·s) of (6.2), held and sampled at the loop rate. :func:`closed_rate_loop`
builds it as a discrete transfer function, T = C_r·G/(1 + C_y·G), and
:func:`hexagcs.tune.angle.design_angle_loop` chooses the angle P of (4.6)/(4.8) around it
with the autopilot's angle loop (its profile's ``angle_loop_form``: loop rate, rate-target
limit, command shaping, the parameter's range).

What the design gives is checked as the rate gains are (margins 30°/6 dB, predicted
overshoot ≤ :data:`hexagcs.tune.angle.OVERSHOOT_MAX_PCT`), and the angle step the
verification flies is sized so that the loop stays linear: the rate target it asks for
within the rate limit, its acceleration within the command's acceleration limit and the
rate controller's output (the D kick P·Δφ·KD/(Tf + Ts) of a D on the error) within its
limit. Where the step is smaller than :data:`STEP_MIN_DEG` the warning says which limit to
raise.

The verification flies an angle step per roll and pitch axis in the autopilot's angle mode
(hexa-sitl and ArduCopter STABILIZE, PX4 STABILIZED) with manual throttle (the hover's,
read over a steady stretch of the altitude hold before), and measures
its rise and overshoot from the log as the rate steps are measured
(:func:`hexagcs.tune.autotune.step_from_record`, the angle against its logged target).
The prediction it is judged against is the same step flown in simulation: the rate
controller against the identified model, with the angle loop, its shaping, its limits and
the command's acceleration limit (:func:`predicted_angle_step`), measured the same way.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import control
import numpy as np

from hexagcs.errors import UnsupportedError
from hexagcs.ident.d2c import c2d_zoh
from hexagcs.tune.angle import (
    OVERSHOOT_MAX_PCT,
    AngleDesign,
    AngleLoopForm,
    design_angle_loop,
    output_per_rad,
)
from hexagcs.tune.angle_trust import (
    RTOL,
    UNTRUSTED_OVERSHOOT_PCT,
    below_excitation,
    model_agreement,
    plant_key,
)
from hexagcs.tune.controllers.base import RateController, simulate_target
from hexagcs.tune.design import step_summary
from hexagcs.tune.plant import Plant

#: Largest and smallest angle step the verification flies (deg).
STEP_MAX_DEG = 5.0
STEP_MIN_DEG = 0.5
#: Share of each limit (rate, acceleration, output) the verification step may use.
LINEAR_SHARE = 0.7
#: How long the angle step is held (s): the angle loop settles within about a second.
STEP_HOLD_S = 2.0
#: The flown angle step agrees with the prediction within these: overshoot points and
#: share of the predicted rise.
OVERSHOOT_AGREE_PCT = 3.0
RISE_AGREE_SHARE = 0.25
#: Goal of the angle step's overshoot (%).
OVERSHOOT_GOAL_PCT = 5.0
#: Size of the probe that reads the controller's linear form (rad/s): far inside every
#: limit of a rate controller.
PROBE = 1e-4
PROBE_SAMPLES = 80
ORDER_MAX = 12


def controller_polys(ctl: RateController) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linear discrete form of a rate controller, u = (n_r·r − n_y·y)/d, read from its
    own update: its responses to an impulse of the target and of the measurement, from
    rest as a flight starts (one period at rest first, as :func:`simulate_target` flies
    it), and the common denominator of least order that reproduces both (Prony's method).

    Returns ``(d, n_r, n_y)`` in ascending powers of z⁻¹, d[0] = 1.
    """

    def impulse(on_target: bool) -> np.ndarray:
        ctl.reset(0.0, 0.0)
        ctl.update(0.0, 0.0)
        out = np.empty(PROBE_SAMPLES)
        for k in range(PROBE_SAMPLES):
            e = PROBE if k == 0 else 0.0
            out[k] = ctl.update(e, 0.0) if on_target else ctl.update(0.0, e)
        return out / PROBE

    h_r, h_y = impulse(True), -impulse(False)
    ctl.reset(0.0, 0.0)
    if not (np.all(np.isfinite(h_r)) and np.all(np.isfinite(h_y))):
        raise ValueError("the rate controller's response is not finite")
    scale = max(float(np.max(np.abs(h_r))), float(np.max(np.abs(h_y))), 1e-30)
    n = PROBE_SAMPLES
    for order in range(ORDER_MAX + 1):
        rows = []
        rhs = []
        for h in (h_r, h_y):
            for k in range(order + 1, n):
                rows.append(h[k - order : k][::-1])
                rhs.append(-h[k])
        a = np.zeros(0)
        if order:
            a = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
        den = np.concatenate(([1.0], a))
        fit = [np.convolve(den, h)[order + 1 : n] for h in (h_r, h_y)]
        if max(float(np.max(np.abs(f))) if f.size else 0.0 for f in fit) < 1e-7 * scale:
            return den, np.convolve(den, h_r)[: order + 1], np.convolve(den, h_y)[: order + 1]
    raise ValueError(f"the rate controller is no linear filter of order ≤ {ORDER_MAX}")


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    return np.concatenate((a, np.zeros(n - a.size)))


def _tf(num: np.ndarray, den: np.ndarray, ts: float) -> control.TransferFunction:
    """A transfer function from polynomials in ascending powers of z⁻¹."""
    n = max(num.size, den.size)
    return control.tf(_pad(num, n), _pad(den, n), ts)


def closed_rate_loop(
    plant: Plant, ctl: RateController, lag: int = 0
) -> tuple[control.TransferFunction, control.TransferFunction]:
    """The closed rate loop as it flies, at the controller's period: rate target → rate,
    T = C_r·G/(1 + C_y·G), and rate target → controller output, C_r/(1 + C_y·G).

    G is the identified plant with its delay, discretised exactly behind the zero-order
    hold of the controller's output (:func:`hexagcs.ident.d2c.c2d_zoh`); the controller's
    form comes from :func:`controller_polys`. ``lag``: periods the rate loop runs behind
    the angle loop (the profile's ``angle_loop_lag``), put in front of both.
    """
    ts = ctl.ts
    b, f = c2d_zoh(np.asarray(plant.num, float), np.asarray(plant.den, float), plant.delay, ts)
    d, n_r, n_y = controller_polys(ctl)
    shift = np.concatenate((np.zeros(lag), [1.0]))
    m = max(np.convolve(d, f).size, np.convolve(n_y, b).size)
    char = _pad(np.convolve(d, f), m) + _pad(np.convolve(n_y, b), m)
    t_num = np.convolve(shift, np.convolve(n_r, b))
    u_num = np.convolve(shift, np.convolve(n_r, f))
    return _tf(t_num, char, ts), _tf(u_num, char, ts)


class AngleTarget:
    """The angle loop as the vehicle runs it, one period at a time, as the rate target of
    :func:`simulate_target`: the command (rad, one value per period) shaped by the form's lag and the
    acceleration limit, its rate fed forward where the form says so, the angle estimated
    by integrating the measured rate (I(z) of :mod:`hexagcs.tune.angle`), the rate target
    P·(θ_t − θ) + ω_t within the rate limit, ``lag`` periods late. :attr:`shaped` keeps the
    shaped command per period (the target the log's angle set-point shows)."""

    def __init__(
        self,
        p: float,
        form: AngleLoopForm,
        command: np.ndarray,
        accel_max: float = 0.0,
        lag: int = 0,
    ) -> None:
        self.p, self.form, self.command = float(p), form, np.asarray(command, float)
        self.accel_max, self.lag = float(accel_max), int(lag)
        self.theta = self.target = self.rate = 0.0
        self.queue = [0.0] * self.lag
        self.shaped: list[float] = []
        self.angle: list[float] = []

    def __call__(self, k: int, y: float) -> float:
        ts, form = self.form.ts, self.form
        self.theta += ts * y
        cmd = float(self.command[min(k, self.command.size - 1)])
        if form.input_tc > 0.0:
            # the lag's rate, stepped forward as ArduCopter's shaping does (never past the
            # command in one period), then its change held to the acceleration limit
            want = (cmd - self.target) / max(form.input_tc, ts)
            if self.accel_max > 0.0:
                step = self.accel_max * ts
                want = min(max(want, self.rate - step), self.rate + step)
            self.rate = want
            self.target += want * ts
        else:
            self.rate, self.target = 0.0, cmd
        r = self.p * (self.target - self.theta) + (self.rate if form.feedforward else 0.0)
        r = min(max(r, -form.rate_max), form.rate_max)
        self.shaped.append(self.target)
        self.angle.append(self.theta)
        if not self.lag:
            return r
        self.queue.append(r)
        return self.queue.pop(0)


def predicted_angle_step(
    plant: Plant,
    ctl: RateController,
    p: float,
    form: AngleLoopForm,
    step_rad: float,
    accel_max: float = 0.0,
    lag: int = 0,
    hold_s: float = STEP_HOLD_S,
) -> dict[str, np.ndarray]:
    """The verification's angle step flown in simulation: ``step_rad`` commanded after
    0.1 s at rest and held ``hold_s``, the rate controller ``ctl`` against ``plant``
    (limits and all) inside :class:`AngleTarget`. The record at the loop rate as the
    verification reads the log: ``t``, ``angle`` (the estimate) and ``ref`` (the shaped
    command)."""
    ts = form.ts
    before = 0.1
    n = int(round((before + hold_s) / ts)) + 1
    t = np.arange(n) * ts
    command = np.where(t >= before, step_rad, 0.0)
    loop = AngleTarget(p, form, command, accel_max, lag)
    simulate_target(plant, ctl, loop, t[-1])
    angle = np.asarray(loop.angle[:n], float)
    ref = np.asarray(loop.shaped[:n], float)
    return {"t": t[: angle.size], "angle": angle, "ref": ref}


@dataclass
class AngleAxis:
    """The angle loop of one axis: its design, checks and verification.

    Attributes
    ----------
    axis : str
    param : str
        The angle P parameter (``ATC_ANG_RLL_P``, ``MC_ROLL_P``).
    previous : float or None
        Its value on the vehicle before.
    model : str
        The rate model whose closed loop the angle P was designed on.
    design : AngleDesign or None
        None when the axis was refused (``refused`` says why).
    form : AngleLoopForm or None
    accel_max : float
        Acceleration limit of the shaped command (rad/s², 0: none).
    step_deg : float
        The verification's angle step (0: not flown).
    predicted : dict
        The verification step as the simulation flies it (:func:`predicted_angle_step`),
        measured as the flight is.
    limits : dict
        What each limit allows of a step (deg): rate, acceleration, output.
    warnings, notes : list of str
    refused : str
    verified : dict
        What the angle-step flight measured, with ``verdict``.
    trust : dict
        Where the design fell back to the reduction: how it agrees with the identified
        model around the angle crossover (:func:`hexagcs.tune.angle_trust.model_agreement`).
    upload : bool
        Whether the design goes up with the rate gains (not where no step can verify it).
    """

    axis: str
    param: str = ""
    previous: float | None = None
    model: str = ""
    design: AngleDesign | None = None
    form: AngleLoopForm | None = None
    accel_max: float = 0.0
    step_deg: float = 0.0
    predicted: dict[str, float] = field(default_factory=dict)
    limits: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    refused: str = ""
    verified: dict[str, Any] = field(default_factory=dict)
    trust: dict[str, Any] = field(default_factory=dict)
    upload: bool = True

    @property
    def params(self) -> dict[str, float]:
        """The parameter to upload (empty when refused or not to be uploaded)."""
        if self.design is None or not self.upload:
            return {}
        return {self.param: round(self.design.p, 3)}

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"param": self.param, "previous": self.previous}
        out["model"] = self.model
        if self.form is not None:
            out["form"] = {
                "rate_hz": self.form.rate_hz,
                "rate_max_dps": math.degrees(self.form.rate_max),
                "input_tc_s": self.form.input_tc,
                "feedforward": self.form.feedforward,
                "accel_max_dps2": math.degrees(self.accel_max),
                "p_range": [self.form.p_min, self.form.p_max],
            }
        if self.design is not None:
            d = self.design
            out.update(
                p=round(d.p, 3),
                bound=d.bound,
                crossover_rad_s=d.crossover,
                rate_bandwidth_rad_s=d.rate_bandwidth,
                pm_deg=d.margins.pm_deg,
                gm_db=d.margins.gm_db,
                designed=step_summary(d.step),
                rate_per_rad=d.rate_per_rad,
                accel_per_rad=d.accel_per_rad,
            )
        out.update(
            uploaded=bool(self.params),
            step_deg=self.step_deg,
            limits_deg=self.limits,
            predicted=self.predicted,
            verified=self.verified,
            model_agreement=self.trust,
            warnings=self.warnings,
            notes=self.notes,
            refused=self.refused,
        )
        return out


def design_axis(
    tu: Any,
    profile: Any,
    params: Mapping[str, float],
    overshoot_max_pct: float = OVERSHOOT_MAX_PCT,
    identified: Mapping[str, Any] | None = None,
    excited_from_hz: float | None = None,
) -> AngleAxis | None:
    """The angle stage of one tuned axis ``tu`` (:class:`hexagcs.tune.pipeline.AxisTune`)
    on the vehicle of ``profile`` with ``params`` (its parameters with the new rate
    gains); None where the autopilot has no angle P on the axis. ``identified``: the
    continuous model identification chose (``{"num", "den", "delay"}``), where the rate
    design may be on another (the robust gate's fallback); default ``tu.plant``.
    ``excited_from_hz``: the lowest frequency the campaign excited the axis at
    (:meth:`hexagcs.campaigns.mission.Mission.lowest_excited_hz`), where known: an angle
    loop crossing below it is designed on an extrapolated model (:func:`hexagcs.tune.angle_trust.below_excitation`)."""
    from hexagcs.continuous import as_continuous

    names = profile.angle_gain_names(tu.axis)
    if not names:
        return None
    out = AngleAxis(tu.axis, param=names["p"])
    if out.param in params:
        out.previous = float(params[out.param])
    if tu.controller is None or not tu.plant:
        out.refused = "no rate design to put the angle loop around: the rate stage refused"
        return out
    ctl = tu.controller
    try:
        form = profile.angle_loop_form(params, tu.axis, ctl.rate_hz)
    except ValueError as exc:
        out.refused = f"the angle loop's settings are not usable ({exc}): check {out.param}"
        return out
    out.form = form
    out.accel_max = float(profile.angle_accel_max(params, tu.axis))
    lag = int(profile.angle_loop_lag)
    # The identified model first (the rate verification's prediction flies it); where its
    # closed rate loop carries no angle loop, the reduction the rate gains were placed on
    # (an identified model may keep a slow unstable pole beside a zero that nearly
    # cancels it: the rate loop flies, and no angle P can catch the pole in the model).
    candidates = [(tu.model or "the identified model", tu.plant)]
    if tu.reduction.get("plant"):
        candidates.append((tu.design_model or "its reduction", tu.reduction["plant"]))
    why = []
    for name, plant_dict in candidates:
        plant = as_continuous(plant_dict)
        try:
            t_rate, u_rate = closed_rate_loop(plant, ctl, lag)
            d = design_angle_loop(t_rate, form, overshoot_max_pct=overshoot_max_pct, rtol=RTOL)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            why.append(f"on {name}: {exc}")
            continue
        out.model = name
        break
    else:
        kept = f"; {out.param} stays at {out.previous:g}" if out.previous is not None else ""
        out.refused = "; ".join(why) + kept
        return out
    if why:
        out.warnings.append(
            f"{tu.axis}: designed on {out.model}, not on the identified model ({why[0]}); "
            "the angle step's verification says whether it holds"
        )
    # The model identification chose, where the design is on another (its reduction, or
    # the model of the robust gate's fallback design): where the two part around the angle
    # crossover, neither is trusted there.
    chosen = identified if identified is not None else tu.plant
    if why or (identified is not None and plant_key(identified) != plant_key(tu.plant)):
        out.trust = model_agreement(as_continuous(chosen), plant, d.crossover)
        if not out.trust["trusted"] and overshoot_max_pct > UNTRUSTED_OVERSHOOT_PCT:
            # A P with more phase margin there, for what the models disagree on.
            d = design_angle_loop(
                t_rate, form, overshoot_max_pct=UNTRUSTED_OVERSHOOT_PCT, rtol=RTOL
            )
            lo, hi = out.trust["band_rad_s"]
            out.warnings.append(
                f"{tu.axis}: the identified model and {out.model} differ by "
                f"{out.trust['mag_db']:.1f} dB / {out.trust['phase_deg']:.0f}° between "
                f"{lo:.2g} and {hi:.2g} rad/s, where the angle loop crosses: {out.param} is "
                f"designed for {UNTRUSTED_OVERSHOOT_PCT:g} % overshoot instead of "
                f"{overshoot_max_pct:g} %; a campaign whose chirps start below "
                f"{lo / (2 * math.pi):.2g} Hz identifies the plant there"
            )
    below_excitation(out, d, excited_from_hz)
    out.design = d
    if d.bound == "max":
        out.notes.append(
            f"{out.param} {d.p:.3g} is the top of its range ({form.p_max:g} 1/s): the rate "
            "loop could carry a faster angle loop"
        )
    _size_step(out, d, t_rate, u_rate, ctl)
    if tu.axis == "yaw":
        out.notes.append(
            f"yaw: {out.param} is designed and checked, not flown: the yaw stick of "
            f"{profile.pilot_angle_mode or 'its angle mode'} commands a rate"
        )
        out.step_deg = 0.0
    elif not profile.pilot_angle_mode:
        out.notes.append(f"{profile.name} has no angle mode hexagcs flies: not verified")
        out.step_deg = 0.0
    elif not _logs_angles(profile, tu.axis):
        # An angle P that cannot be verified is not uploaded: the vehicle keeps its own.
        out.upload = False
        out.step_deg = 0.0
        out.notes.append(
            f"{out.param} {d.p:.3g} is designed and checked, not uploaded: hexagcs does not "
            f"read {profile.name}'s logged attitude yet, so no angle step would verify it; "
            f"set it by hand (hexagcs params set {out.param} {d.p:.3g}) and fly a step"
        )
    if out.step_deg > 0.0:
        rec = predicted_angle_step(
            plant, ctl, d.p, form, math.radians(out.step_deg), out.accel_max, lag
        )
        out.predicted = _measure(rec, math.radians(out.step_deg))
    return out


def continuous_of(model: Any) -> dict[str, Any] | None:
    """A model's continuous ``{"num", "den", "delay"}`` (None without one)."""
    if model is None or isinstance(model, Mapping):
        return model
    cont = getattr(model, "continuous", None)
    if cont is None:
        return None
    return cont if isinstance(cont, Mapping) else cont.to_dict()


def _logs_angles(profile: Any, axis: str) -> bool:
    """Whether the profile's log keeps ``axis``'s angle and its target (PX4's ULog keeps
    both as quaternions, which :mod:`hexagcs.logfiles.ulog` turns into Euler angles)."""
    try:
        signals = profile.log_signals()
    except UnsupportedError:  # a profile without log signals: nothing to measure a step from
        return False
    return axis in signals.angle and axis in signals.ref_angle


def _size_step(
    out: AngleAxis,
    d: AngleDesign,
    t_rate: control.TransferFunction,
    u_rate: control.TransferFunction,
    ctl: RateController,
) -> None:
    """The verification's step within :data:`LINEAR_SHARE` of each limit, with a warning
    that names the limit when it allows less than :data:`STEP_MIN_DEG`."""
    form = out.form
    limits = {}
    if math.isfinite(form.rate_max) and d.rate_per_rad > 0:
        limits["rate"] = math.degrees(LINEAR_SHARE * form.rate_max / d.rate_per_rad)
    # The acceleration limit shapes the command's rate only (the design's rate target is
    # the shaped one); without shaping there is nothing it slows.
    if out.accel_max > 0 and form.input_tc > 0:
        per_rad = 1.0 / (form.input_tc * form.ts)  # the lag's first change of rate
        limits["acceleration"] = math.degrees(LINEAR_SHARE * out.accel_max / per_rad)
    u_per_rad = output_per_rad(d.p, t_rate, form, u_rate)
    if math.isfinite(ctl.out_max) and u_per_rad > 0:
        limits["output"] = math.degrees(LINEAR_SHARE * ctl.out_max / u_per_rad)
    out.limits = {k: round(v, 3) for k, v in limits.items()}
    # The acceleration limit only ramps the shaped command's rate: the prediction flies it
    # (AngleTarget), so it does not bound the step; the others leave the linear design.
    bounding = {k: v for k, v in limits.items() if k != "acceleration"}
    allowed = min([STEP_MAX_DEG, *bounding.values()])
    out.step_deg = round(max(allowed, STEP_MIN_DEG), 2)
    if "acceleration" in limits and limits["acceleration"] < out.step_deg:
        out.notes.append(
            f"the command's acceleration limit ramps the shaped command of steps above "
            f"{limits['acceleration']:.2g}°: the prediction flies the ramp as the vehicle does"
        )
    if allowed < STEP_MIN_DEG:
        which = min(bounding, key=bounding.get, default="")
        fix = {
            "rate": f"raise the rate limit (it allows {limits.get('rate', 0):.2g}°)",
            "output": (
                f"a {STEP_MIN_DEG:g}° step drives the rate controller's output past its limit "
                "(the D kick of the error): lower the rate D or its set-point weight, or "
                "raise the output limit"
            ),
        }.get(which, "")
        if fix:
            out.warnings.append(
                f"{out.axis}: the angle step the verification flies ({STEP_MIN_DEG:g}°) is "
                f"beyond the linear range; {fix}"
            )


def angle_stage(
    tunes: Mapping[str, Any],
    profile: Any,
    params: Mapping[str, float],
    identified: Mapping[str, Any] | None = None,
    excited_from_hz: Mapping[str, float] | None = None,
) -> dict[str, AngleAxis]:
    """:func:`design_axis` for every tuned axis that has an angle P; ``params``: the
    vehicle's with the new rate gains; ``identified``: per axis the model identification
    chose (an :class:`hexagcs.ident.model.Model` or its continuous mapping), where a rate
    design may be on another; ``excited_from_hz``: per axis the lowest frequency the
    campaign excited."""
    out = {}
    for ax, tu in tunes.items():
        if not tu.params:
            continue
        a = design_axis(
            tu,
            profile,
            params,
            identified=continuous_of((identified or {}).get(ax)),
            excited_from_hz=(excited_from_hz or {}).get(ax),
        )
        if a is not None:
            out[ax] = a
    return out


def with_angle_loops(
    tunes: list[Any],
    profile: Any,
    params: Mapping[str, float],
    excited_from_hz: Mapping[str, float] | None = None,
) -> list[Any]:
    """Rate designs as autotune uploads them: each tuned axis of ``tunes``
    (:class:`hexagcs.tune.pipeline.AxisTune`) copied with the angle P designed on its
    closed rate loop (:func:`design_axis`) among its parameters, and the angle stage's
    findings among its notes and warnings. ``params``: the vehicle's (a campaign's
    manifest records them); ``excited_from_hz``: per axis the lowest frequency the
    campaign excited (:func:`hexagcs.campaigns.manifest.recorded_excitation`).

    New rate gains under the angle P they were not designed with can fly unstable: a rate
    loop with little derivative leaves the outer loop less phase than the old gains did
    (on hexa-sitl, designs from a short campaign left ATC_ANG_RLL_P 4 at −17° of phase
    margin, and the angle P designed on them kept 56–81°).
    """
    out = []
    for tu in tunes:
        if not tu.params:
            out.append(tu)
            continue
        a = design_axis(
            tu,
            profile,
            {**params, **tu.params},
            excited_from_hz=(excited_from_hz or {}).get(tu.axis),
        )
        if a is None:
            out.append(tu)
            continue
        tu = replace(tu, params={**tu.params, **a.params}, warnings=list(tu.warnings))
        tu.notes = list(tu.notes)
        if a.design is None:
            kept = f"{a.previous:g}" if a.previous is not None else "the vehicle's value"
            tu.warnings.append(
                f"angle: {a.param} not designed ({a.refused}): the rate gains would fly under "
                f"{a.param} {kept}, which nothing has checked around them; fly them with "
                "`hexagcs autotune`, whose angle stage and steps check both"
            )
        else:
            d = a.design
            tu.notes.append(
                f"angle: {a.param} {d.p:.3g} 1/s designed on this rate loop (PM "
                f"{d.margins.pm_deg:.0f}°, step overshoot {d.step.overshoot_pct:.1f} %)"
                + (f", was {a.previous:g}" if a.previous is not None else "")
            )
        tu.notes.extend(f"angle: {n}" for n in a.notes)
        tu.warnings.extend(f"angle: {w}" for w in a.warnings)
        out.append(tu)
    return out


def stage_params(stage: Mapping[str, AngleAxis]) -> dict[str, float]:
    """The angle P parameters of a stage, to upload with the rate gains."""
    out: dict[str, float] = {}
    for a in stage.values():
        out.update(a.params)
    return out


def _measure(rec: Mapping[str, np.ndarray], amplitude: float) -> dict[str, float]:
    """A simulated step measured as the flight's (:func:`_angle_step`)."""
    from hexagcs.tune.autotune import step_from_record

    out = step_from_record(rec["t"], rec["angle"], rec["ref"], amplitude=amplitude)
    out.pop("log_gap_s", None)
    return out


def angle_mission(stage: Mapping[str, AngleAxis], profile: Any, altitude: float = 5.0):
    """The angle-step verification: a step per axis of the stage with a step size, flown
    with the sticks in the autopilot's angle mode (``manual_angle``), no position loop
    on the sticks (it would command angles of its own into the step)."""
    from hexagcs.campaigns.mission import parse_mission
    from hexagcs.tune.autotune import verification_head

    parts = verification_head("verify_angle", "pilot", profile, altitude) + [
        "position_hold = false",
        "manual_angle = true",
        "[mission.params]",
        *(f"{k} = {v:g}" for k, v in profile.verify_params.items() if k.startswith("LOG_")),
    ]
    for ax, a in stage.items():
        if a.step_deg <= 0.0:
            continue
        parts += [
            "[[manoeuvre]]",
            f'name = "{ax}_angle_step"',
            f'axis = "{ax}"',
            'input = "angle"',
            'signal = "step"',
            f"amplitude = {a.step_deg:g}",
            f"duration_s = {STEP_HOLD_S:g}",
            'use = "validation"',
        ]
    return parse_mission("\n".join(parts) + "\n", Path("verify_angle.toml"))


def verdict(
    predicted: Mapping[str, float], flown: Mapping[str, float], extrapolated: bool = False
) -> tuple[str, list[str]]:
    """The flown angle step against the prediction in words, and warnings that say what
    to do where it differs. ``extrapolated``: the prediction rests on a model extrapolated
    below the campaign's excitation (:func:`hexagcs.tune.angle_trust.below_excitation`),
    which is then what a difference is put down to."""
    os_f, os_p = flown.get("overshoot_pct", math.nan), predicted.get("overshoot_pct", math.nan)
    rise_f, rise_p = flown.get("rise_s", math.nan), predicted.get("rise_s", math.nan)
    warnings = []
    agree_os = abs(os_f - os_p) <= OVERSHOOT_AGREE_PCT
    agree_rise = abs(rise_f - rise_p) <= RISE_AGREE_SHARE * rise_p
    if (not agree_os or not agree_rise) and extrapolated:
        warnings.append(
            f"the angle step flew {os_f:.1f} % overshoot and {rise_f * 1000:.0f} ms rise "
            f"against {os_p:.1f} % and {rise_p * 1000:.0f} ms predicted on a model extrapolated "
            "below the campaign's excitation: fly a campaign whose chirps start lower (the "
            "angle stage's warning says where) to predict it"
        )
    elif not agree_os or not agree_rise:
        warnings.append(
            f"the angle step flew {os_f:.1f} % overshoot and {rise_f * 1000:.0f} ms rise "
            f"against {os_p:.1f} % and {rise_p * 1000:.0f} ms predicted: the rate loop does "
            "not fly as its model says; fly the rate verification's doublet against the "
            "design (design_vs_flight) and identify again where it misses"
        )
    if os_f > OVERSHOOT_GOAL_PCT:
        warnings.append(
            f"the angle step overshot {os_f:.1f} % (goal ≤ {OVERSHOOT_GOAL_PCT:g} %): lower "
            "the angle P (hexagcs autotune designs it for 4 % on the model)"
        )
    if not (agree_os and agree_rise) and extrapolated:
        return "not as predicted on the extrapolated model", warnings
    words = (
        "flew as designed"
        if agree_os and agree_rise
        else "overshoot as designed, rise not"
        if agree_os
        else "rise as designed, overshoot not"
        if agree_rise
        else "not as designed"
    )
    return words, warnings


async def verify_angles(
    address: str,
    stage: Mapping[str, AngleAxis],
    out: Path,
    profile: Any,
    vehicle: Any = None,
    progress: Any = None,
) -> dict[str, dict[str, Any]]:
    """Fly the angle steps of ``stage`` (:func:`angle_mission`) and measure each from its
    dataset against its prediction; fills each axis's ``verified`` and returns them.
    ``vehicle`` and ``progress``: the ground station's own connection and the flight's
    progress, as for the rate steps (:class:`hexagcs.campaigns.runner.Options`).

    Raises :class:`hexagcs.tune.autotune.VerificationError` when a step flown measured
    nothing (no record, or the angle never reached 90 % of its target).
    """
    from hexagcs.campaigns.runner import Options, run_campaign
    from hexagcs.tune.autotune import VerificationError, require_flown, step_measured

    flown_axes = {ax: a for ax, a in stage.items() if a.step_deg > 0 and a.design is not None}
    if not flown_axes:
        return {}
    opts = Options(address=address, vehicle=vehicle, progress=progress, fit_to_vehicle=False)
    camp = await run_campaign(angle_mission(flown_axes, profile), out, opts)
    require_flown(camp, "the angle steps")
    results = {}
    for ax, a in flown_axes.items():
        path = out / "datasets" / f"{ax}_angle_step.npz"
        m = _angle_step(path, math.radians(a.step_deg)) if path.exists() else {}
        if not step_measured(m):
            raise VerificationError(
                f"{ax}: the angle step measured no rise (no record of it, or the angle never "
                "reached 90 % of its target in the log): the angle P is not verified"
            )
        m["dataset"] = str(path.relative_to(out))
        m["flight_s"] = float(camp.sim_s)
        m["verdict"], warnings = verdict(a.predicted, m, bool(a.trust.get("extrapolated")))
        a.verified = m
        a.warnings += [f"{ax}: {w}" for w in warnings]
        results[ax] = m
    return results


def _angle_step(path: Path, amplitude: float) -> dict[str, float]:
    """An angle step's rise and overshoot from its dataset: the angle against the angle
    target the log holds (its ``angle`` and ``ref`` columns), as the rate steps are read
    (:func:`hexagcs.tune.autotune.step_from_record`)."""
    from hexagcs.tune.autotune import step_from_record

    z = np.load(path)
    recorded = z["recorded"] if "recorded" in z.files else None
    return step_from_record(z["t"], z["angle"], z["ref"], recorded, amplitude=amplitude)


def stage_summary(stage: Mapping[str, AngleAxis]) -> dict[str, Any]:
    """The angle section of ``autotune.json``."""
    return {ax: a.as_dict() for ax, a in stage.items()}
