"""One axis's design for one plant: dominant pole placement (chapter 6) over the pole grid
of the autopilot's loop model, checked as the discrete controller flies it.

* :func:`tune_axis` places the dominant poles for one plant: the fastest pole pair of the
  grid that passes the checks, or the pole pair it is given (:func:`design_at`).
* :func:`result_of` gives a design's checks and the vehicle's parameters as an
  :class:`AxisTune`, with the warnings that say why a choice was made.

Which models the designs are made on, and the entry every front door calls, are
:mod:`hexagcs.tune.pipeline`'s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from hexagcs.autopilots.loops import loop_controller, loop_model
from hexagcs.continuous import as_continuous
from hexagcs.errors import HexaError
from hexagcs.tune.analysis import StepMetrics, designed_step_metrics
from hexagcs.tune.checks import CheckReport, OnboardLoop, Thresholds, check, step_overshoots
from hexagcs.tune.controllers.base import RateController
from hexagcs.tune.controllers.base import flown_loop_response as controller_loop_response
from hexagcs.tune.dominant_poles import DominantPoleDesign, design
from hexagcs.tune.margins import flown_margins, frequency_grid, margins_from_response
from hexagcs.tune.plant import Plant

ZETAS = (0.7, 0.9)  # damping of the dominant poles (≈ 5 % and ≈ 0.2 % overshoot of (C.7))
# The pole grids (OMEGA_GRID, FAST_OMEGA_GRID) are each loop model's (LoopModel.omega_grid).
# Phase margin, degrees, as flown: designs on smoke-campaign models with 45-48° flew
# 10-12 points over their designed overshoot; those with 57° flew within 2.
PM_WANTED = 50.0
STEP_TOLERANCE = 10.0  # percentage points between the flown and the designed overshoot
FULL_CHECKS = 6  # candidates whose flown step is simulated before settling for the first
#: ... and with a predictor of the verification's noisy step (a fraction of a second each),
#: enough to walk the grid down to pairs several times slower than the fastest with margin.
NOISY_CHECKS = 24
LOCUS_POINTS = 600  # frequencies the margins along a pole pair's root locus are read on

M_GRID = (3.0, 2.0, 1.5)  # dominance factors, strictest first (the thesis used 2 for yaw)
DEFAULT_M = M_GRID[0]

#: Field metadata of what stays out of the JSON summary (objects and arrays for callers).
_LOCAL = {"json": False}

#: The discrete controller an autopilot flies for a design's gains.
ControllerFor = Callable[[DominantPoleDesign], RateController]


@dataclass
class AxisTune:
    """One axis from its data to the vehicle's gains.

    Attributes
    ----------
    axis : str
        ``"roll"``, ``"pitch"`` or ``"yaw"``.
    model : str
        Name of the identified model the gains are designed on, e.g. ``"armax(2,2,1,1)"``.
    plant : dict
        Its continuous form, ``ContinuousModel.to_dict()``.
    fit : float or None
        That model's validation simulation fit (%).
    lam : complex or None
        The upper dominant pole λ of the design; None when there is no design.
    m : float or None
        The dominance factor of the design.
    kp, ki, kd : float
        Continuous gains (chapter 6); 0 without a design.
    params : dict
        Parameter name → value for the vehicle; empty when the axis is not tuned.
    margins, designed, flown : dict
        Margins (designed and as flown), designed and flown step metrics.
    warnings : list of str
        What the checks found and why a model, pole pair or m was chosen.
    notes : list of str
        What the checks found that is expected for this plant, said as facts (a negative
        gain margin around an unstable or integrating plant is a lower gain limit).
    error : str
        Why the axis has no result at all (identification failed); empty otherwise.
    verified : dict
        What the verification flight measured (filled by autotune).
    predicted : dict
        The verification's step as the tuner predicts it, measured as the flight is: the
        gains' discrete controller against the identified model, driven the way the
        vehicle's verification drives its rate loop (ArduCopter: ACRO's stick shaping and
        attitude correction), from :meth:`hexagcs.autopilots.base.LoopModel.verification_step`
        (filled by autotune).
    noisy : dict
        The verification's step as the design's ``predictor`` scored it: flown with the
        vehicle's gyro noise fed back and measured as the flight is (PX4's grey box,
        :class:`hexagcs.autopilots.px4.plant.NoisyVerification`); empty without one.
    design_model : str
        The model the poles were placed on: :attr:`model`, or its low-order reduction
        (:mod:`hexagcs.tune.reduce`) when the full model had no feasible design.
    reduction : dict
        That reduction (``Reduction.as_dict``, with its error against the truth where the
        simulator knows it); empty when the design is on the identified model itself.
    closed_loop : dict
        The designed closed loop Gc(s) of (6.3), ``{"num", "den"}`` (the reference path
        with the set-point weights, where there are some).
    setpoint : dict
        The set-point weights chosen after the poles, the step they fly and why
        (:class:`hexagcs.tune.setpoint.WeightChoice`); empty where the controller has none.
    design, check, controller : DominantPoleDesign, CheckReport, RateController or None
        The design, its reality checks and the discrete controller they flew (not in
        :meth:`as_dict`).
    source : TuneSource or None
        The models and validation data the axis was tuned from (not in :meth:`as_dict`).
    """

    axis: str
    model: str = ""
    plant: dict[str, Any] = field(default_factory=dict)
    fit: float | None = None
    lam: complex | None = None
    m: float | None = None
    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0
    params: dict[str, float] = field(default_factory=dict)
    margins: dict[str, float] = field(default_factory=dict)
    designed: dict[str, float] = field(default_factory=dict)
    flown: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    error: str = ""
    verified: dict[str, float] = field(default_factory=dict)
    predicted: dict[str, float] = field(default_factory=dict)
    noisy: dict[str, float] = field(default_factory=dict)
    closed_loop: dict[str, list[float]] = field(default_factory=dict)
    design_model: str = ""
    reduction: dict[str, Any] = field(default_factory=dict)
    setpoint: dict[str, Any] = field(default_factory=dict)
    design: DominantPoleDesign | None = field(default=None, repr=False, metadata=_LOCAL)
    check: CheckReport | None = field(default=None, repr=False, metadata=_LOCAL)
    controller: RateController | None = field(default=None, repr=False, metadata=_LOCAL)
    source: TuneSource | None = field(default=None, repr=False, metadata=_LOCAL)

    @property
    def gains(self) -> dict[str, float]:
        """The vehicle's parameters (:attr:`params`), as the UI uploads them."""
        return self.params

    @property
    def pole(self) -> complex | None:
        """The dominant pole λ (:attr:`lam`)."""
        return self.lam

    def as_dict(self) -> dict[str, Any]:
        """The JSON summary of the axis (``autotune.json``)."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.metadata != _LOCAL}
        d["lam"] = [self.lam.real, self.lam.imag] if self.lam is not None else None
        return d


@dataclass
class TuneSource:
    """What an axis was tuned from, kept to tune it again for another pole or m.

    Attributes
    ----------
    models : list of Model
        The identified models (process fallbacks included).
    best : Model
        The model identification chose.
    val : IdData or None
        The validation record (for the model-against-data plot).
    loop : OnboardLoop or None
        The rate loop the axis was tuned for.
    how : dict
        The rest of what it was tuned for (``autopilot``, ``settings``, ``overshoot_max``
        as :func:`hexagcs.tune.pipeline.tune_from_models` takes them).
    """

    models: list
    best: Any
    val: Any = None
    loop: OnboardLoop | None = None
    how: dict[str, Any] = field(default_factory=dict)


def step_summary(m: StepMetrics) -> dict[str, float]:
    """Rise time, overshoot and settling time of step metrics, as the JSON summary has them."""
    return {"rise_s": m.rise_s, "overshoot_pct": m.overshoot_pct, "settling_s": m.settling_s}


def result_of(
    axis: str,
    d: DominantPoleDesign,
    loop: OnboardLoop,
    controller: ControllerFor | None = None,
    plant: Plant | None = None,
) -> AxisTune:
    """Gains and checks of a design.

    ``controller`` builds the discrete controller that flies the design (default the
    loop's own, :func:`hexagcs.autopilots.loops.loop_controller`) and gives the parameters; ``plant`` is the
    identified plant the checks fly it against when the design was made for another
    (default the design's). The controller is built before the checks run, so settings
    it refuses fail first.
    """
    ctl = controller(d) if controller else loop_controller(loop, d.kp, d.ki, d.kd)
    params = ctl.params(axis)
    rep = check(d, loop, axis=axis, controller=ctl, plant=plant)
    # The target the loop is given is shaped for what the vehicle can do, not for the
    # design: from the identified plant, the same for every design on it.
    shaping, shaping_notes = loop_model(ctl.autopilot).target_shaping(axis, plant or d.plant)
    params.update(shaping)
    dm, fm = rep.designed_margins, rep.flown_margins
    return AxisTune(
        axis=axis,
        plant=(plant if plant is not None else d.plant).to_dict(),
        lam=d.lam,
        m=d.m,
        kp=float(d.kp),
        ki=float(d.ki),
        kd=float(d.kd),
        params={k: float(v) for k, v in params.items()},
        margins={
            "gm_db": dm.gm_db,
            "pm_deg": dm.pm_deg,
            "flown_gm_db": fm.gm_db,
            "flown_pm_deg": fm.pm_deg,
        },
        designed=step_summary(designed_step_metrics(d)),
        flown=step_summary(rep.flown_step),
        warnings=list(rep.warnings),
        notes=list(rep.notes) + shaping_notes,
        closed_loop={"num": [float(x) for x in d.cl_num], "den": [float(x) for x in d.cl_den]},
        design=d,
        check=rep,
        controller=ctl,
    )


def design_at(
    axis: str,
    plant: Mapping[str, Any] | Plant,
    lam: complex,
    m: float,
    loop: OnboardLoop,
    kp: float | None = None,
    *,
    design_plant: Plant | None = None,
    controller: ControllerFor | None = None,
) -> AxisTune:
    """Dominant pole placement at the given λ (and KP, if given), checked.

    ``design_plant`` is the plant the poles are placed for when the autopilot's controller
    adds to the identified ``plant`` (ArduPilot's error filter); ``controller`` as in
    :func:`result_of`.

    Raises
    ------
    HexaError
        When the design is infeasible or the controller refuses a setting.
    """
    plant = as_continuous(plant)
    d = design(design_plant or plant, lam, m, kp=kp)
    return result_of(axis, d, loop, controller, plant if design_plant is not None else None)


def grid_designs(
    plant: Plant,
    axis: str,
    loop: OnboardLoop,
    m: float,
    autopilot: str | None = None,
    omega_max: float = math.inf,
    settings: Mapping[str, float] | None = None,
    looser: tuple[float, ...] = (),
    check_plant: Plant | None = None,
):
    """Designs over the pole grid, fastest first (slower than ``omega_max`` rad/s), with
    gains the vehicle accepts, each with the controller that flies it (None: hexa-sitl's
    PID with ``loop``'s settings). ``settings``: what the vehicle's controller keeps besides
    P, I and D (``controller_for``'s filters, ``imax``, ``ff``; its defaults otherwise).
    ``looser``: dominance factors tried at each pole pair after ``m``.

    ``check_plant``: the model the loop is flown against (default ``plant``). Where the
    loop model tries KP along the root locus (its ``kp_steps``) and ``check_plant`` is
    given, each pole pair and setting comes at the smallest KP of :func:`locus_designs`
    whose loop as flown on ``check_plant`` keeps :data:`PM_WANTED` (at the one with the
    most margin where none does): the thesis's smallest KP of the −mα rule wherever that
    one keeps the margin."""
    settings = dict(settings or {})
    model = loop_model(autopilot or loop.autopilot)
    target = model.design_plant(plant, axis, settings.get("flte_hz"))
    along = check_plant is not None and tuple(model.kp_steps) != (1.0,)
    # Per pole pair, each setting the controller may fly (the vehicle's first): a pair
    # that keeps its margin only with a faster derivative filter still comes before the
    # slower pairs.
    choices = model.settings_choices(settings, loop.rate_hz, axis)
    for w0 in model.omega_grid:
        if w0 >= omega_max:
            continue
        for zeta in ZETAS:
            lam = complex(-zeta * w0, w0 * math.sqrt(1 - zeta**2))
            for m_try in (m, *looser):
                try:
                    d = design(target, lam, m_try)
                except HexaError:
                    continue
                if not _usable(d):
                    continue
                if not along:
                    for ctl in model.grid_controllers(d, axis, loop, choices):
                        yield d, ctl
                    continue
                on_locus = locus_designs(d, model.kp_steps)
                for chosen in choices:
                    best = _kp_with_margin(on_locus, axis, loop, chosen, model, check_plant)
                    if best is not None:
                        yield best


def _usable(d: DominantPoleDesign) -> bool:
    """Finite gains and a positive P: the sign gate every grid design passes."""
    return all(math.isfinite(x) for x in (d.kp, d.ki, d.kd)) and d.kp > 0


def locus_designs(d: DominantPoleDesign, steps: tuple[float, ...]) -> list[DominantPoleDesign]:
    """The designs at λ of ``d`` (placed at the smallest KP of the −mα rule, §6.1) for KP
    ``steps`` times that one, keeping those where the other poles still lie left of −mα
    and the gains pass the sign gate; ``d`` itself first.

    λ and λ̄ are roots of P0 + KP·P1 for every KP (6.6); only the other poles and the
    PID's zeros move along the root locus, and with them D's lead where the loop crosses
    over. On an ArduCopter roll plant behind its gyro filter the smallest KP at
    λ = −22.4 ± 22.9j gave a negative D (refused), twice it 46° as flown and 2.5 times
    it 52° (P 0.137, D 0.0010).
    """
    out = [d]
    for k in steps:
        if k == 1.0:
            continue
        try:
            dk = design(d.plant, d.lam, d.m, kp=k * d.kp, order=d.pade_order)
        except (HexaError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            continue
        if _usable(dk) and dk.kd >= 0.0 and dk.abscissa < dk.boundary:
            out.append(dk)
    return out


def _kp_with_margin(
    designs: list[DominantPoleDesign],
    axis: str,
    loop: OnboardLoop,
    chosen: Mapping[str, float],
    model: Any,
    plant: Plant,
) -> tuple[DominantPoleDesign, RateController] | None:
    """Of ``designs`` (one pole pair along its root locus, KP rising), the first whose loop
    flown with the controller setting ``chosen`` against ``plant`` keeps
    :data:`PM_WANTED`, with that controller; where none does, the one with the most phase
    margin; None when the vehicle accepts none. A larger KP than the smallest counts only
    while its gain margin as flown stays at the checks'
    :attr:`~hexagcs.tune.checks.Thresholds.gm_min_db` (or at the smallest KP's, where that
    was less): the margin in phase is not bought with one in gain. The margins are read
    on one grid of :data:`LOCUS_POINTS` frequencies for the whole locus; the chosen
    design's are read again in full by the checks."""
    omega = frequency_grid(designs[0], LOCUS_POINTS)
    gm_floor = Thresholds().gm_min_db
    best: tuple[float, DominantPoleDesign, RateController] | None = None
    for i, dk in enumerate(designs):
        for ctl in model.grid_controllers(dk, axis, loop, [chosen]):
            try:
                om, resp = controller_loop_response(plant, ctl, omega)
                mg = margins_from_response(resp, om)
            except (HexaError, ValueError):
                continue
            if i == 0:
                gm_floor = min(gm_floor, mg.gm_db)
            elif not mg.gm_db >= gm_floor:
                continue
            pm = mg.pm_deg if math.isfinite(mg.pm_deg) else -math.inf
            if pm >= PM_WANTED:
                return dk, ctl
            if best is None or pm > best[0]:
                best = (pm, dk, ctl)
    return None if best is None else (best[1], best[2])


def _hand_pole_refusals(tu: AxisTune, axis: str) -> list[str]:
    """Why the gains of a design at a given pole pair may not leave hexagcs: a P that is not
    positive, or a value the autopilot refuses (``RateController.refusals``)."""
    out = []
    if not tu.kp > 0.0:
        out.append(f"KP = {tu.kp:.4g} (a rate loop needs a positive P)")
    if tu.controller is not None:
        out += tu.controller.refusals(axis)
    if out:
        out.append(
            "these gains would turn the loop around or off, so they are not proposed; "
            "choose a faster pole pair or a smaller m, or let hexagcs choose the pole"
        )
    return out


def _flies_as_wanted(
    d: DominantPoleDesign,
    ctl: RateController | None,
    plant: Plant,
    loop: OnboardLoop,
    predictor: Callable[[DominantPoleDesign, RateController | None], dict] | None = None,
) -> tuple[float, float | None, bool]:
    """(phase margin as flown, flown overshoot, whether the flown step keeps the designed
    overshoot within :data:`STEP_TOLERANCE`). The margin (frequency domain) is cheap; the
    step is simulated only for a design with :data:`PM_WANTED` (otherwise the overshoot is
    None). With a ``predictor`` (:func:`tune_axis`) the overshoot is the one it predicts and
    the designed step is not judged."""
    try:
        pm = flown_margins(d, loop, ctl, plant).pm_deg
    except HexaError:
        return -math.inf, None, False
    if not math.isfinite(pm):
        return -math.inf, None, False
    if pm < PM_WANTED:
        return pm, None, False
    if predictor is not None:
        predicted = predictor(d, ctl).get("overshoot_pct", math.inf)
        return pm, predicted if math.isfinite(predicted) else math.inf, True
    designed_os, flown_os = step_overshoots(d, loop, ctl, plant)
    return pm, flown_os, abs(flown_os - designed_os) <= STEP_TOLERANCE


def tune_axis(
    axis: str,
    cont: Mapping[str, Any] | Plant,
    loop: OnboardLoop,
    m: float = DEFAULT_M,
    omega_max: float = math.inf,
    autopilot: str | None = None,
    lam: complex | None = None,
    settings: Mapping[str, float] | None = None,
    overshoot_max: float = math.inf,
    check_plant: Plant | None = None,
    predictor: Callable[[DominantPoleDesign, RateController | None], dict] | None = None,
) -> AxisTune:
    """Design for one plant: at ``lam`` if given (hexa-sitl), else with the fastest pole
    pair on the grid that passes the checks (phase and gain margin as flown, flown step
    close to the design, flown overshoot at most ``overshoot_max`` %). Without a feasible
    design the result has no gains and says why.

    ``cont``: an identified model's ``continuous`` (or its ``{"num", "den", "delay"}``
    dict). Only grid pairs slower than ``omega_max`` (rad/s) are tried once a faster design
    was dropped. ``autopilot`` names the rate controller that flies the gains (hexa-sitl,
    arducopter, px4; :mod:`hexagcs.tune.controllers`); ``loop`` gives its rate and output
    limit (for ArduPilot and PX4 e.g. ``OnboardLoop(rate_hz=400, out_max=1)``), the step
    and the simulation rate; ``settings`` what the vehicle's controller keeps besides the
    gains (:func:`grid_designs`). ``overshoot_max``: the axis's design target for the
    flown step (an autopilot profile's ``design_overshoot_max``); a pair that passes
    everything else but overshoots more is used only when none keeps it, with a warning.
    ``check_plant``: the model the checks fly the designs against when ``cont`` is a
    reduction of it (:mod:`hexagcs.tune.reduce`); default ``cont`` itself.

    ``predictor``: the step the verification would measure for a candidate, ``predictor(d,
    controller)`` giving its ``overshoot_pct`` and ``rise_s`` (PX4's grey box flown with
    the vehicle's gyro noise fed back, which lifts a step's peak as measured more the
    faster the loop), with its own bound ``predictor.overshoot_max``. With one, the
    overshoot the bound judges is the predicted one (``overshoot_max`` is not used): of
    the pairs with the margin, each also with the dominance factors of :data:`M_GRID`
    looser than ``m``, the fastest whose predicted overshoot keeps the bound (the designed
    step's promise is not judged: the prediction is the step as flown), else the one
    predicted to overshoot least, with a warning."""
    plant = as_continuous(cont)
    checked = plant if check_plant is None else as_continuous(check_plant)
    if lam is not None:
        # The pole pair asked for, flown by the autopilot's controller (the loop's own
        # for hexa-sitl), placed for the plant its controller adds to.
        model = loop_model(autopilot or loop.autopilot)
        settings = dict(settings or {})
        # a KP along the pair's root locus, as a multiple of the −mα rule's smallest (the
        # joint filter design's D-term trade flew that one)
        kp_step = settings.pop("kp_step", None)
        target = model.design_plant(plant, axis, settings.get("flte_hz"))
        lam_text = f"{lam.real:.3g}{lam.imag:+.3g}j"
        try:
            kp = None
            if kp_step is not None and float(kp_step) != 1.0:
                kp = float(kp_step) * design(target, lam, m).kp
            tu = design_at(
                axis,
                checked,
                lam,
                m,
                loop,
                kp=kp,
                design_plant=None if target is checked else target,
                controller=model.design_controller(axis, loop, settings),
            )
        except (HexaError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # Numerical trouble with an odd model is a result to show, not a crash.
            why = str(exc) if isinstance(exc, HexaError) else f"{type(exc).__name__}: {exc}"
            return AxisTune(
                axis, plant=plant.to_dict(), warnings=[f"λ = {lam_text}, m = {m:g}: {why}"]
            )
        # A pole pair typed by hand passes the same sign gate as the grid's
        # (grid_designs): a negative gain turns the loop around, a zero P turns it off.
        refused = _hand_pole_refusals(tu, axis)
        if refused:
            return AxisTune(
                axis,
                plant=plant.to_dict(),
                warnings=[f"λ = {lam_text}, m = {m:g}: " + "; ".join(refused)],
            )
        return tu
    # The fastest pair whose loop, as flown (discrete PID, hold, delay), keeps a phase
    # margin of PM_WANTED and whose flown step keeps the designed overshoot (within the
    # check's tolerance) and the axis's overshoot bound; failing the bound, the fastest
    # that passes the rest; failing that, the fastest with the margin, then the pair with
    # the largest flown margin. Gain margins are reported but not used to choose: an
    # identified plant with an unstable pole makes every stabilising loop conditionally
    # stable (negative GM), as (6.14) was. The flown margins are cheap (frequency domain);
    # the full check with its time simulation runs only on pairs that have the margin.
    best_pm: tuple[Any, float] | None = None  # largest flown margin seen
    first_ok = None  # fastest pair with the margin
    first_tolerant = None  # fastest pair with the margin and the step, over the bound
    chosen = None
    screened = 0
    if predictor is not None:
        overshoot_max = getattr(predictor, "overshoot_max", math.inf)
    bounded = math.isfinite(overshoot_max)
    limit = (NOISY_CHECKS if predictor is not None else 2 * FULL_CHECKS) if bounded else FULL_CHECKS
    scored: dict[int, dict] = {}  # id of the design → its predicted step
    scorer = None
    if predictor is not None:
        # The overshoot the verification would measure, with the vehicle's noise: the
        # step as flown is what is judged, so the designed step's promise is not.
        def scorer(d, ctl):
            scored[id(d)] = predictor(d, ctl)
            return scored[id(d)]

    # Scored with the noise, each pair is also tried with the looser dominance factors: at
    # one speed they fed back less of it (a PX4 SIH pitch at λ = −14.4 ± 7.0j: predicted
    # 36 % with m = 3, 32 % with 2, 30 % with 1.5).
    looser = tuple(x for x in M_GRID if x < m) if predictor is not None else ()
    for d, ctl in grid_designs(
        plant, axis, loop, m, autopilot, omega_max, settings, looser, check_plant=checked
    ):
        pm, flown_os, tolerant = _flies_as_wanted(d, ctl, checked, loop, scorer)
        if not math.isfinite(pm):
            continue
        if best_pm is None or pm > best_pm[1]:
            best_pm = ((d, ctl), pm)
        if flown_os is None:
            continue
        if first_ok is None:
            first_ok = (d, ctl)
        screened += 1
        if tolerant:
            if flown_os <= overshoot_max:
                chosen = (d, ctl)
                break
            if first_tolerant is None or (predictor is not None and flown_os < first_tolerant[2]):
                first_tolerant = (d, ctl, flown_os)
        if screened >= limit:
            break
    bound_warning = ""
    if chosen is None and first_tolerant is not None:
        chosen = first_tolerant[:2]
        what = "predicted with the gyro's noise" if predictor is not None else "flown"
        least = ", the least of those scored" if predictor is not None else ""
        bound_warning = (
            f"{what} overshoot {first_tolerant[2]:.0f} % > {overshoot_max:g} % (the {axis} "
            f"design target{least}): no pole pair on the grid with the margin kept it"
        )
    if chosen is None:
        chosen = first_ok if first_ok is not None else (best_pm[0] if best_pm else None)
    if chosen is None:
        return AxisTune(
            axis,
            plant=plant.to_dict(),
            warnings=["no dominant pole pair on the grid gave gains the vehicle accepts"],
        )
    d, ctl = chosen
    refined = None
    if predictor is not None and ctl is not None and hasattr(predictor, "refine"):
        # The placed gains are where the predictor's own search starts (PX4's: KP, KI,
        # KD and FF around them, for the tracking the verification would measure).
        refined = predictor.refine(d, ctl, checked)
    placed = ctl
    if refined is not None:
        ctl, scored[id(d)] = refined
    out = result_of(axis, d, loop, None if ctl is None else lambda _: ctl, checked)
    if predictor is not None:
        out.noisy = scored.get(id(d)) or predictor(d, ctl)
    if refined is not None and ctl is not placed:
        _say_refined(out, d, ctl)
        refined_os = out.noisy.get("overshoot_pct", math.inf)
        refined_max = getattr(predictor, "refined_bound", overshoot_max)
        bound_warning = (
            ""
            if refined_os <= refined_max
            else f"predicted with the gyro's noise overshoot {refined_os:.0f} % > "
            f"{refined_max:g} % (the {axis} design target): neither a pole pair on the "
            "grid with the margin nor the gains refined around it kept it"
        )
    if bound_warning:
        out.warnings.append(bound_warning)
    # a filter setting the design changes is said, with why
    out.notes += loop_model(autopilot or loop.autopilot).setting_changes(
        dict(settings or {}), out.params, axis
    )
    return out


def _say_refined(out: AxisTune, d: DominantPoleDesign, ctl: RateController) -> None:
    """Record on ``out`` that its gains are ``ctl``'s, refined from the pole placement's
    ``d``: KP, KI, KD become the ones the refined parameters fly (the loop model's
    ``flown_pid``) and a note says how they moved."""
    kp, ki, kd = loop_model(ctl.autopilot).flown_pid(out.params, out.axis)
    out.notes.append(
        f"gains refined from the placed KP {d.kp:.4g}, KI {d.ki:.4g}, KD {d.kd:.4g} to "
        f"KP {kp:.4g}, KI {ki:.4g}, KD {kd:.4g}: the verification's tracking predicted with "
        f"the gyro's noise {out.noisy.get('track_rms_dps', math.nan):.2f} deg/s at "
        f"{out.noisy.get('overshoot_pct', math.nan):.1f} % overshoot"
    )
    out.kp, out.ki, out.kd = float(kp), float(ki), float(kd)
