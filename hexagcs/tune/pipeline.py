"""From data to gains, one path for ``hexagcs tune``, ``hexagcs autotune`` and the terminal UI.

data → models → design → checks → gains:

* :func:`ident_and_tune` identifies one axis (``hexagcs.ident.identify``, every default
  structure) and hands the models to :func:`tune_from_models`; when none of them gives a
  design, the integrating process models P2DI and P1DI are fitted and tried.
* :func:`tune_from_models` refuses models whose validation fit is below
  :data:`MIN_FIT_PCT` (gains designed on a model that is not the vehicle never fly), then
  tries the models in order of fit, relaxing the dominance factor m only when no model
  gives a design; on the pole grid it prefers designs that keep the phase margin as flown
  and promise at most :data:`DESIGNED_OS_MAX` overshoot.
* :func:`tune_axis` places the dominant poles for one plant: the fastest pole pair of the
  grid that passes the checks, or the pole pair it is given (:func:`design_at`).

Every step returns an :class:`AxisTune`: the model used, the design, its checks and the
vehicle's parameters, with the warnings that say why a choice was made.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from hexagcs.autopilots.base import AXIS_CODES, KnownPlant, Profile
from hexagcs.autopilots.loops import loop_controller, loop_model
from hexagcs.continuous import as_continuous
from hexagcs.errors import HexaError, UsageError
from hexagcs.tune.analysis import designed_step_metrics, step_horizon, step_metrics
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.controllers.base import simulate_step
from hexagcs.tune.design import (  # noqa: F401  (the design's names, as the pipeline's)
    DEFAULT_M,
    M_GRID,
    PM_WANTED,
    STEP_TOLERANCE,
    ZETAS,
    AxisTune,
    TuneSource,
    design_at,
    grid_designs,
    result_of,
    step_summary,
    tune_axis,
)
from hexagcs.tune.margins import flown_margins
from hexagcs.tune.plant import Plant
from hexagcs.tune.reduce import design_truth, reduce_and_tune, truth_error  # noqa: F401

#: Phase margin (degrees, as flown) a design must keep on every model that fits its data
#: near its own (:func:`near_fit_pct`) before it may fly: on an ArduCopter pitch the
#: fastest design among near fits (an ARMAX's, 15 ms promised) kept 29° on a two-stage OE
#: fitting a point better, and flew 45 ms with 30 % overshoot; a P2's design kept 50° on
#: all five and promised 17-22 ms.
PM_HOLD = 45.0
#: A model judges the designs of the other near fits only where its own design reaches at
#: least this share of theirs (|λ|): a model that took only a slow pair describes the
#: band beyond its reach with poles the data did not see (an ArduCopter roll OE(3,3,1)
#: fitting as well as a P2, with a resonance at 246 rad/s, took 5 rad/s and called the
#: P2's 32 rad/s design unstable; that design flew, and the OE's flew 110°/s off target).
REACH_SHARE = 0.5
#: Validation fit (points) within which the models that give a design compete on how fast
#: it flies: a model that fits a point or two better but takes only a slow pole pair (an
#: ArduCopter pitch ARX(4,3,1), λ = −2.8 ± 2.9j, rise 0.3 s) does not decide alone.
FIT_NEAR_PCT = 3.0
#: ... or within this share of the best fit's misfit (100 − fit), where that is more: at
#: 74 % the next five points say little. On an ArduCopter pitch campaign an ARX(2,1,1)
#: fitting 73.9 % took 36 rad/s that the two-stage OE, the P2 and a frequency-domain fit
#: (68.8, 68.4 and 67.8 %) all called unstable, and it oscillated at ±50°/s in flight.
FIT_NEAR_SHARE = 0.25


def near_fit_pct(best_fit: float) -> float:
    """Validation fit points within which models count as near the best (``best_fit``, %)
    one: :data:`FIT_NEAR_PCT`, or :data:`FIT_NEAR_SHARE` of its misfit where that is more."""
    return max(FIT_NEAR_PCT, FIT_NEAR_SHARE * (100.0 - best_fit))


#: Validation fit (simulation, %) a model needs before gains designed on it may fly: below
#: it the model is not the vehicle, and every check run on the model proves nothing.
MIN_FIT_PCT = 50.0
#: Designed step overshoot (%) above which the next model is tried. The dominant poles
#: promise 5 % (ζ = 0.7); the PID's zeros make 15-25 % of a good design. A plant whose
#: other poles and zeros push it past 30 % is one the −mα rule does not describe: an
#: ARX model of the smoke campaign with a spurious unstable pole designed 38 %, flew
#: 47 %, and its flown doublet fitted the design to 37 %.
DESIGNED_OS_MAX = 30.0
#: What :class:`TuneSource` keeps of how an axis was tuned.
HOW_KEYS = ("autopilot", "settings", "overshoot_max")
FALLBACK_PROCESS_TYPES = ("P2DI", "P1DI")


def fallback_designs(axis: str, models: Sequence, loop: OnboardLoop, m: float = DEFAULT_M):
    """The designs an axis may fall back on when its chosen one fails on drawn vehicles,
    one list per model, lazily.

    Models that fit their validation data to :data:`MIN_FIT_PCT` come in the order of
    their fit; each list holds the grid's pole pairs (fastest first, hexa-sitl's grid)
    whose gains the vehicle accepts and whose designed overshoot is at most
    :data:`DESIGNED_OS_MAX`. These are designs only, without the reality checks (the
    phase margin as flown and the flown step cost about a second and a half each):
    :func:`checked_fallback` runs them on the few that fly well on drawn vehicles.
    """
    ranked = sorted(
        (x for x in models if x.fit_sim is not None and x.fit_sim >= MIN_FIT_PCT),
        key=lambda x: -x.fit_sim,
    )
    for model in ranked:
        if model.continuous is None:
            continue
        plant = as_continuous(model.continuous)
        group = []
        for d, _ in grid_designs(plant, axis, loop, m):
            try:
                designed = step_summary(designed_step_metrics(d))
            except (HexaError, ValueError, ArithmeticError, np.linalg.LinAlgError):
                continue
            if not designed["overshoot_pct"] <= DESIGNED_OS_MAX:
                continue
            ctl = loop_controller(loop, d.kp, d.ki, d.kd)
            tu = AxisTune(
                axis=axis,
                plant=plant.to_dict(),
                lam=d.lam,
                m=d.m,
                kp=float(d.kp),
                ki=float(d.ki),
                kd=float(d.kd),
                params={k: float(v) for k, v in ctl.params(axis).items()},
                designed=designed,
                design=d,
                controller=ctl,  # what flies it, for the outer loop designed on it
            )
            group.append(_named(tu, model))
        yield group


def checked_fallback(
    tu: AxisTune, loop: OnboardLoop, overshoot_max: float = math.inf
) -> tuple[AxisTune | None, str]:
    """A design of :func:`fallback_designs` with its reality checks, when it passes what a
    chosen design passes: the phase margin :data:`PM_WANTED` as flown, a flown step
    within :data:`STEP_TOLERANCE` of the designed one. A flown overshoot over the axis's
    design target ``overshoot_max`` (a profile's ``design_overshoot_max``) is said in a
    warning, as :func:`tune_axis` says it. Returns (tune or None, why not)."""
    try:
        out = result_of(tu.axis, tu.design, loop, None, as_continuous(tu.plant))
    except (HexaError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return None, f"checks failed: {exc}"
    pm = out.margins.get("flown_pm_deg", -math.inf)
    if not pm >= PM_WANTED:
        return None, f"phase margin as flown {pm:.0f}° < {PM_WANTED:g}°"
    gap = abs(out.flown["overshoot_pct"] - out.designed["overshoot_pct"])
    if not gap <= STEP_TOLERANCE:
        return None, f"flown step {gap:.0f} points from the design's"
    if not out.flown["overshoot_pct"] <= overshoot_max:
        out.warnings.append(
            f"flown overshoot {out.flown['overshoot_pct']:.0f} % > {overshoot_max:g} % (the "
            f"{tu.axis} design target): the robust screen had no design that kept it"
        )
    _named(out, SimpleNamespace(name=tu.model, fit_sim=tu.fit))
    return out, ""


def _m_grid(m: float) -> tuple[float, ...]:
    """``m`` first, then the looser factors of :data:`M_GRID`."""
    return (m, *(x for x in M_GRID if x < m))


def tune_from_models(
    axis: str,
    models: list,
    best,
    loop: OnboardLoop,
    omega_max: float = math.inf,
    *,
    lam: complex | None = None,
    m: float = DEFAULT_M,
    autopilot: str | None = None,
    settings: Mapping[str, float] | None = None,
    overshoot_max: float = math.inf,
    predictor: Callable[[Any, Any], dict] | None = None,
) -> tuple[AxisTune, Any]:
    """Tune on the best-fitting model; if no design is feasible there (e.g. a slow zero
    that a closed-loop pole cannot leave, so the −mα rule fails, §6.3), try the other
    identified models in order of validation fit, and only then relax m. Models that fit
    their validation data under :data:`MIN_FIT_PCT` are never used. ``omega_max`` keeps
    only grid poles slower than that (rad/s). With ``lam`` None the
    pole pair comes from the grid (:func:`tune_axis`) and a design that keeps
    :data:`PM_WANTED` as flown and at most :data:`DESIGNED_OS_MAX` overshoot is preferred
    to the next model's; the models fitting within :func:`near_fit_pct` points of the
    first one with such a design compete with it, and the design whose flown step rises
    fastest is used (:func:`fastest_flown`). With ``lam`` given, the first model that takes
    it is used. ``autopilot``, ``settings`` and ``overshoot_max``: the rate controller the
    gains are for and the axis's design target, as in :func:`tune_axis`; ``predictor``:
    the step the verification would measure for a candidate on the first model (a grey
    box's, with the vehicle's noise: :func:`tune_axis`). Returns (tune, model used)."""
    ranked = [best] + sorted(
        (x for x in models if x is not best),
        key=lambda x: -(x.fit_sim if x.fit_sim is not None else -1e9),
    )
    fits = [x.fit_sim for x in ranked if x.fit_sim is not None and math.isfinite(x.fit_sim)]
    ranked = [x for x in ranked if x.fit_sim is not None and x.fit_sim >= MIN_FIT_PCT]
    how = {"autopilot": autopilot, "settings": settings, "overshoot_max": overshoot_max}
    source = TuneSource(list(models), best, loop=loop, how=how)
    if not ranked:
        top = f"{max(fits):.0f} %" if fits else "none"
        warning = (
            f"not tuned: no model fits its validation data to {MIN_FIT_PCT:g} % "
            f"(best {top}); the gains on the vehicle stay (fly a cleaner campaign: "
            "see the campaign's warnings and events)"
        )
        return _named(AxisTune(axis, warnings=[warning], source=source), best), best
    plants = [(model, model.continuous) for model in ranked if model.continuous is not None]
    m_grid = _m_grid(m)
    # a model of fewer poles than the vehicle's plant has designs only where no model of
    # enough poles gives one (its design is then the fallback)
    min_poles = loop_model(autopilot or loop.autopilot).min_plant_poles

    def tune_axis_for(m_try: float) -> Callable[..., AxisTune]:
        def run(cont, check_plant):
            return tune_axis(
                axis,
                cont,
                loop,
                m_try,
                omega_max,
                autopilot,
                lam=lam,
                settings=settings,
                overshoot_max=overshoot_max,
                check_plant=check_plant,
                predictor=predictor if cont is plants[0][1] else None,
            )

        return run

    fallback = None  # the first feasible design
    with_margin = None  # the first with the phase margin but a wild designed step
    simple = None  # the first model with a good design but fewer poles than the plant has
    good: list[tuple[AxisTune, Any]] = []  # designs with the margin and a calm step
    last_refusal = ""
    for m_try in m_grid:
        for model, cont in plants:
            if good and model.fit_sim < good[0][1].fit_sim - near_fit_pct(good[0][1].fit_sim):
                continue
            tu = tune_axis_for(m_try)(cont, None)
            if not tu.params and model is best:
                # The best model explains the data but the −mα rule cannot place its slow
                # poles and zeros: design on its low-order reduction over the band that
                # matters, before any worse model (§6.1).
                tu = reduce_and_tune(
                    axis,
                    model,
                    loop_model(autopilot or loop.autopilot).omega_grid,
                    tu,
                    tune_axis_for(m_try),
                )
            if not tu.params:
                last_refusal = tu.warnings[-1] if tu.warnings else ""
                continue
            _named(tu, model).source = source
            if (m_try != m_grid[0] or model is not best) and not good:
                why = "had no feasible design" + (
                    "" if with_margin is None else " within the overshoot bound"
                )
                if simple is best:
                    why = f"has fewer than the {min_poles} poles the vehicle's rate plant has"
                tu.warnings.insert(
                    0,
                    f"designed on {model.name} with m = {m_try:g}: the best "
                    f"model ({best.name}) with m = {m_grid[0]:g} {why}",
                )
            if lam is not None:
                return tu, model  # the pole pair asked for, on the best model that takes it
            margin = tu.margins.get("flown_pm_deg", 0.0) >= PM_WANTED
            calm = tu.designed.get("overshoot_pct", math.inf) <= DESIGNED_OS_MAX
            if margin and calm and plant_poles(cont) >= min_poles:
                good.append((tu, model))
                continue
            if margin and calm and simple is None:
                simple = model
            if margin and with_margin is None:
                with_margin = (tu, model)
            if fallback is None:
                fallback = (tu, model)
        if good:
            return fastest_flown(good, loop)
    chosen = with_margin or fallback
    if chosen is None:
        warnings = ["no identified model gave a feasible design"]
        if lam is not None and last_refusal:
            warnings.append(last_refusal)
        return _named(AxisTune(axis, warnings=warnings, source=source), best), best
    tu = chosen[0]
    pm = tu.margins.get("flown_pm_deg", math.nan)
    if not pm >= PM_WANTED:
        tu.warnings.append(
            f"phase margin as flown {pm:.0f}° < {PM_WANTED:g}°: no model gave a design with "
            "the margin; the flown step will overshoot more than designed (fly another "
            "campaign, or tune its model at a slower pole pair: hexagcs tune MODEL --pole)"
        )
    overshoot = tu.designed.get("overshoot_pct", math.inf)
    if not overshoot <= DESIGNED_OS_MAX:
        tu.warnings.append(
            f"designed overshoot {overshoot:.0f} % > {DESIGNED_OS_MAX:g} %: "
            "no model gave a calmer design"
        )
    return chosen


def plant_poles(plant: Any) -> int:
    """Poles of a continuous plant model (its denominator's degree)."""
    den = np.trim_zeros(np.atleast_1d(np.asarray(as_continuous(plant).den, dtype=float)), "f")
    return max(den.size - 1, 0)


def _flown_on(
    tu: AxisTune, plant: Plant, loop: OnboardLoop, pm_min: float = -math.inf
) -> tuple[float, float, float]:
    """(phase margin °, overshoot %, rise s) of ``tu``'s controller flown against ``plant``
    (−inf margin, inf overshoot and rise where that loop is unstable or diverges). Below
    ``pm_min`` the step is not flown (NaN overshoot and rise). The step is flown for three
    times the design's own settling time at most: its peak and rise come well before."""
    d = tu.design
    try:
        pm = flown_margins(d, loop, tu.controller, plant).pm_deg
    except HexaError:
        pm = -math.inf
    pm = pm if math.isfinite(pm) else -math.inf
    if pm < pm_min:
        return pm, math.nan, math.nan
    settle = tu.flown.get("settling_s")
    horizon = step_horizon(d)
    if settle is not None and math.isfinite(settle) and settle > 0:
        horizon = min(horizon, 3.0 * settle)
    t, y, _ = simulate_step(plant, tu.controller, loop.step, horizon, loop.sim_rate_hz)
    if not np.all(np.isfinite(y)):
        return -math.inf, math.inf, math.inf
    m = step_metrics(t, y / loop.step, 1.0)
    rise = m.rise_s if math.isfinite(m.rise_s) else math.inf
    return pm, m.overshoot_pct, rise


def _holds_on_near_models(
    candidates: Sequence[tuple[AxisTune, Any]], loop: OnboardLoop
) -> list[tuple[float, list[str], float]]:
    """Per candidate, how its design flies on the other near-fitting models: the slowest
    rise among them all (its own included), where it loses :data:`PM_HOLD` or overshoots
    more than :data:`STEP_TOLERANCE` points over its own flown step, and its least phase
    margin as flown. Only the models whose own design reaches :data:`REACH_SHARE` of its
    pole pair judge it."""
    out = []
    for tu, model in candidates:
        least_pm = tu.margins.get("flown_pm_deg", -math.inf)
        own_os = tu.flown.get("overshoot_pct", math.inf)
        own_rise = tu.flown.get("rise_s", math.inf)
        worst = own_rise if own_rise is not None and math.isfinite(own_rise) else math.inf
        lost: list[str] = []
        reach = REACH_SHARE * abs(tu.lam) if tu.lam is not None else math.inf
        for other_tu, other in candidates:
            if other is model or other.continuous is None:
                continue
            if other_tu.lam is None or abs(other_tu.lam) < reach:
                continue  # a model only slow pairs control says nothing of this one's band
            pm, os_, rise = _flown_on(tu, other.continuous, loop, PM_HOLD)
            least_pm = min(least_pm, pm)
            if pm < PM_HOLD:
                lost.append(f"{other.name} (PM {pm:.0f}°)")
                continue
            worst = max(worst, rise)
            if not os_ <= own_os + STEP_TOLERANCE:
                lost.append(f"{other.name} (PM {pm:.0f}°, overshoot {os_:.0f} %)")
        out.append((worst, lost, least_pm))
    return out


def fastest_flown(
    candidates: Sequence[tuple[AxisTune, Any]], loop: OnboardLoop | None = None
) -> tuple[AxisTune, Any]:
    """Of designs on models that fit nearly alike (the first is the best-fitting one's),
    the one whose step as flown rises fastest; the first on a tie. A choice other than the
    first says so in its first warning.

    With ``loop``, each design is also flown on the other models: those data cannot tell
    apart from its own. Only designs that keep :data:`PM_HOLD` on all of them, overshooting
    at most :data:`STEP_TOLERANCE` points more than on their own model, compete, on the
    slowest rise among the models; when none does, the one with the most margin where it
    holds least is used, with a warning that says where it does not hold. Without
    ``loop``, designs compete on the rise on their own model."""
    first = candidates[0]

    def rise(c: tuple[AxisTune, Any]) -> float:
        r = c[0].flown.get("rise_s", math.inf)
        return r if r is not None and math.isfinite(r) else math.inf

    first_lost: list[str] = []
    if loop is None or len(candidates) == 1:
        chosen = min(candidates, key=rise)  # min keeps the first of equals
        how, first_how = rise(chosen), rise(first)
    else:
        judged = _holds_on_near_models(candidates, loop)
        held = [i for i, (_, lost, _) in enumerate(judged) if not lost]
        first_lost = judged[0][1]
        if not held:
            # None holds everywhere: the one with the most margin where it holds least.
            i = max(range(len(judged)), key=lambda k: judged[k][2])
            tu, model = candidates[i]
            tu.warnings.append(
                f"no design on the models that fit alike holds on all of them; this one "
                f"({model.name}'s) keeps the most margin where it holds least "
                f"({judged[i][2]:.0f}°): {', '.join(judged[i][1])}. Fly a cleaner campaign "
                "before trusting it"
            )
            return candidates[i]
        best = min(held, key=lambda i: judged[i][0])  # the first of equals
        chosen = candidates[best]
        how, first_how = judged[best][0], judged[0][0]
    if chosen is first or not (first_lost or how < first_how):
        return first
    tu, model = chosen
    if tu.warnings and tu.warnings[0].startswith(f"designed on {model.name} with m = "):
        tu.warnings.pop(0)
    slowest = " at the slowest on the models within reach" if loop is not None else ""
    other = (
        f"the design on {first[1].name} ({first[1].fit_sim:.1f} %) does not hold on "
        + ", ".join(first_lost)
        if first_lost
        else f"that of {first[1].name} ({first[1].fit_sim:.1f} %, within "
        f"{near_fit_pct(first[1].fit_sim):.3g} points) in {first_how * 1000:.0f} ms"
    )
    tu.warnings.insert(
        0,
        f"designed on {model.name} ({model.fit_sim:.1f} % fit): its flown step rises in "
        f"{how * 1000:.0f} ms{slowest}, {other}",
    )
    return chosen


def _named(tu: AxisTune, model) -> AxisTune:
    """Name the model ``tu`` was designed on (or, without a design, the best one)."""
    tu.model = model.name
    tu.fit = model.fit_sim
    if not tu.design_model:
        tu.design_model = model.name
    return tu


def ident_and_tune(
    axis: str,
    est,
    val,
    truth,
    loop: OnboardLoop,
    lam: complex | None = None,
    m: float = DEFAULT_M,
    autopilot: str | None = None,
    settings: Mapping[str, float] | None = None,
    overshoot_max: float = math.inf,
    process_types: Sequence[str] = (),
    known_plants: Callable[[Any, Any, Any, float], Iterable[KnownPlant]] | None = None,
) -> tuple[AxisTune, Any, dict[str, Any]]:
    """Identify one axis and tune it for ``autopilot``'s rate controller (``settings`` and
    ``overshoot_max`` as in :func:`tune_axis`); returns (tune, model used, summary row).

    ``known_plants``: the plants the autopilot's profile knows the structure of,
    ``known_plants(est, val, identification's result, loop_rate_hz)`` (its
    :meth:`~hexagcs.autopilots.base.Profile.known_plants`: PX4's grey box, ArduCopter's
    plant behind its gyro filter). Each is designed on in turn before the identified
    models, which are tried only where none gives a design: their known lags are the
    vehicle's own, where the black-box models traded them for slower poles. One marked
    ``near_fit_only`` is tried only where it fits the validation record within
    :func:`near_fit_pct` of the best; a grey box is tried whatever its fit.

    ``process_types``: process models fitted besides identification's own when it chose
    another type (an autopilot profile's ``competing_process_types``); they compete in
    :func:`tune_from_models` like the other models, by fit and, within
    :func:`near_fit_pct`, by how fast their design flies.

    Raises
    ------
    HexaError
        When identification fails (no usable data).
    """
    from hexagcs.ident.modelfile import to_summary_dict
    from hexagcs.ident.pipeline import identify

    r = identify(est, validation=val, truth=truth)
    for ptype in process_types:
        if any(x.structure == "process" and x.orders.get("type") == ptype for x in r.models):
            continue
        try:
            extra = identify(est, "process", ptype, validation=val, truth=truth)
        except HexaError:
            continue
        r.models.append(extra.models[0])
        r.truth.update(extra.truth)
    how = {
        "lam": lam,
        "m": m,
        "autopilot": autopilot,
        "settings": settings,
        "overshoot_max": overshoot_max,
    }
    tu = None
    about = None
    best_fit = r.best.fit_sim if r.best.fit_sim is not None else -math.inf
    for known in known_plants(est, val, r, loop.rate_hz) if known_plants is not None else ():
        r.models.append(known.model)
        if about is None:
            about = known.about
        fit = known.model.fit_sim
        if known.near_fit_only and not (
            fit is not None and fit >= best_fit - near_fit_pct(best_fit)
        ):
            continue
        tried, tried_on = tune_from_models(
            axis, [known.model], known.model, loop, predictor=known.predictor, **how
        )
        if tried.params:
            tu, used = tried, tried_on
            break
    if tu is None:
        tu, used = tune_from_models(axis, r.models, r.best, loop, **how)
    if not tu.params:
        # The models of the default structures gave no design: an ARX whose continuous form
        # does not exist (a pole on the negative real axis), a slow zero the −mα rule cannot
        # leave. The plant is an integrator behind lags: the integrating process models
        # without a zero are the simplest faithful ones left.
        for ptype in FALLBACK_PROCESS_TYPES:
            try:
                extra = identify(est, "process", ptype, validation=val, truth=truth)
            except HexaError:
                continue
            model = extra.models[0]
            r.models.append(model)
            r.truth.update(extra.truth)
            tried, tried_on = tune_from_models(axis, [model], model, loop, **how)
            if tried.params:
                tried.warnings.insert(
                    0, f"designed on {model.name}: no default model gave a feasible design"
                )
                tu, used = tried, tried_on
                break
        # Without a design on a fallback either, the axis keeps why the default models
        # gave none (not that the last fallback fitted poorly).
    tu.source = TuneSource(r.models, r.best, r.val, loop, {k: how[k] for k in HOW_KEYS})
    from hexagcs.ident.pipeline import DISTURBANCE_WARN, disturbance_of, disturbance_warning

    disturbance = disturbance_of(r)
    if disturbance["share"] is not None and disturbance["share"] > DISTURBANCE_WARN:
        tu.warnings.append(disturbance_warning(axis, disturbance))
    summ = to_summary_dict(used)
    row = {
        "structure": summ["structure"],
        "orders": summ["orders"],
        "fit_sim": summ.get("fit_sim"),
        "fit_pred": summ.get("fit_pred"),
        "truth": _truth_errors(r, used),
        "best_fit": r.best.name,
        "choice": r.choice,
    }
    row["disturbance"] = disturbance
    if about is not None:
        row["grey_box"] = about
    if used.name in r.unstable_notes:
        row["unstable"] = r.unstable_notes[used.name]
    if tu.reduction and truth is not None:
        tu.reduction["error_vs_truth"] = truth_error(as_continuous(tu.reduction["plant"]), truth)
    row["design_model"] = tu.design_model or used.name
    row["design_truth"] = design_truth(tu, used, truth) or row["truth"]
    return tu, used, row


def _truth_errors(result, model) -> dict[str, float] | None:
    cmp = result.truth.get(model.name)
    if cmp is None:
        return None
    return {
        "max_mag_err_db": float(np.max(np.abs(cmp.mag_err_db))),
        "max_phase_err_deg": float(np.max(np.abs(cmp.phase_err_deg))),
    }


def tune_dataset_axis(
    axis: str,
    est,
    val,
    truth,
    profile: Profile,
    params: Mapping[str, float],
    lam: complex | None = None,
    m: float = DEFAULT_M,
    loop: OnboardLoop | None = None,
) -> tuple[AxisTune, Any, dict[str, Any]]:
    """The tuning entry: one axis's data to the gains of ``profile``'s autopilot as the
    vehicle with ``params`` flies them, for autotune, the terminal UI and a campaign
    directory alike (:func:`ident_and_tune` with the profile's loop model, its controller
    settings, its design target and its competing process models).

    ``loop``: the rate loop (default ``profile.tuning_loop(params)``).

    Raises
    ------
    HexaError
        When identification fails (no usable data); UnsupportedError when hexagcs has no
        model of the profile's rate controller.
    """
    model = profile.loop_model()
    if model is None:
        raise profile.unsupported("its rate controller: nothing to tune")
    return ident_and_tune(
        axis,
        est,
        val,
        truth,
        loop if loop is not None else profile.tuning_loop(params),
        lam,
        m,
        autopilot=model.key,
        settings=profile.controller_settings(params, axis) if axis in AXIS_CODES else {},
        overshoot_max=profile.design_overshoot_max.get(axis, math.inf),
        process_types=profile.competing_process_types,
        known_plants=lambda e, v, r, rate_hz: profile.known_plants(e, v, r, params, axis, rate_hz),
    )


def campaign_profile(campaign_dir: str | Path) -> tuple[Profile, dict[str, float]]:
    """The profile and the vehicle's parameters a campaign directory's manifest recorded.

    Raises
    ------
    hexagcs.ident.IdentError
        When the manifest cannot be read.
    """
    from hexagcs.autopilots import manifest_profile
    from hexagcs.ident.errors import IdentError

    path = Path(campaign_dir) / "manifest.json"
    if not path.exists():
        return manifest_profile({}), {}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise IdentError(f"{path}: unreadable manifest ({exc})") from exc
    params = doc.get("parameters") if isinstance(doc, dict) else None
    clean = {k: float(v) for k, v in (params or {}).items() if isinstance(v, (int, float))}
    return manifest_profile(doc), clean


def campaign_loop(profile: Profile, params: Mapping[str, float], sets: Mapping) -> OnboardLoop:
    """The rate loop a campaign's gains are designed for: the profile's, from the vehicle's
    ``params``, at the rate the log held the controller's output at where the parameters
    do not say it (PX4: :meth:`~hexagcs.autopilots.base.Profile.logged_loop`). ``sets``:
    the campaign's data sets, axis → (estimation, validation), as ``read_campaign`` gives
    them. The loop rate moves the grid's pole pairs: autotune and the UI design on the same.
    """
    return profile.logged_loop(
        profile.tuning_loop(params),
        [1.0 / est.hold_ts for est, _ in sets.values() if est.hold_ts > 0],
    )


def tune_campaign(
    campaign_dir: str | Path,
    lam: complex | None = None,
    m: float = DEFAULT_M,
    profile: Profile | None = None,
) -> list[AxisTune]:
    """:func:`tune_dataset_axis` for every axis a campaign directory has data for, one after
    the other, for the autopilot its manifest names (or ``profile``); an axis whose
    identification fails says so in :attr:`AxisTune.error`.

    Raises
    ------
    hexagcs.ident.IdentError
        When the directory has no data sets at all.
    UnsupportedError
        When hexagcs has no model of the autopilot's rate controller.
    """
    from hexagcs.ident.datafiles import read_campaign

    recorded, params = campaign_profile(campaign_dir)
    profile = profile or recorded
    if profile.loop_model() is None:
        raise profile.unsupported("its rate controller: nothing to tune")
    sets, truths = read_campaign(campaign_dir)
    loop = campaign_loop(profile, params, sets)
    results = []
    for axis, (est, val) in sets.items():
        try:
            tu, _, _ = tune_dataset_axis(
                axis, est, val, truths.get(axis), profile, params, lam, m, loop
            )
        except HexaError as exc:
            tu = AxisTune(axis, error=f"identification: {exc}")
        results.append(tu)
    return results


def retune(
    results: Sequence[AxisTune],
    loop: OnboardLoop | None = None,
    lam: complex | None = None,
    m: float = DEFAULT_M,
) -> list[AxisTune]:
    """Tune again for another pole and dominance factor, on the models already identified,
    for what each axis was tuned for (its loop unless ``loop`` is given: the profile's,
    ``Profile.tuning_loop``)."""
    out = []
    for r in results:
        if r.source is None:
            out.append(r)
            continue
        src = r.source
        use = loop if loop is not None else src.loop
        if use is None:
            raise UsageError(
                f"{r.axis}: tuned for no rate loop; give the vehicle's (Profile.tuning_loop)"
            )
        tu, _ = tune_from_models(r.axis, src.models, src.best, use, lam=lam, m=m, **src.how)
        tu.source = src
        out.append(tu)
    return out


def validation_trace(tu: AxisTune) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time (s from the start), measured output and the simulated output of the model the
    axis was tuned on, over its validation record; empty arrays when there is none."""
    from hexagcs.ident.validate import compare

    empty = np.zeros(0)
    src = tu.source
    model = None
    if src is not None:
        model = next((x for x in src.models if x.name == tu.model), None)
    if model is None or src.val is None:
        return empty, empty, empty
    _, yhat = compare(model, src.val.u, src.val.y)
    return src.val.t - src.val.t[0], np.asarray(src.val.y), np.asarray(yhat)


def all_gains(results: Sequence[AxisTune]) -> dict[str, float]:
    """The parameters of every axis that was tuned."""
    out: dict[str, float] = {}
    for r in results:
        out.update(r.params)
    return out
