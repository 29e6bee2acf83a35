"""The whole loop: campaign → log → identification → tuning → upload → verification.

``hexagcs autotune MISSION --out DIR`` flies the mission's identification campaign, fits
rate models per axis, designs PID gains by dominant pole placement (chapter 6) choosing the
fastest dominant poles that pass the reality checks (the thesis picked them by hand and
its gains failed in flight, §6.3.4), uploads them, flies rate steps to verify them and
writes one report. ``hexagcs verify`` flies only the verification.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import signal
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hexagcs import jsontext, paramfile
from hexagcs.campaigns.mission import Mission, parse_mission
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.continuous import as_continuous
from hexagcs.errors import HexaError, RefusedError
from hexagcs.tune.analysis import designed_step_metrics, step_metrics
from hexagcs.tune.checks import OnboardLoop, check, step_overshoots
from hexagcs.tune.controllers import controller_for, design_plant
from hexagcs.tune.dominant_poles import design
from hexagcs.tune.gains import onboard_gains, refusals
from hexagcs.tune.margins import design_margins, flown_margins
from hexagcs.tune.plant import Plant
from hexagcs.workers import PRELOAD, cpu_pool
from sitl.fileio import atomic_write_text

ZETAS = (0.7, 0.9)  # damping of the dominant poles (≈ 5 % and ≈ 0.2 % overshoot of (C.7))
OMEGA_GRID = (12.0, 10.0, 8.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.5, 1.0)  # rad/s, fastest first
# ArduPilot's and PX4's rate loops run at 400 Hz: a loop can be several times faster than
# hexa-sitl's 60 Hz allows; the slow end stays for plants that need it.
FAST_OMEGA_GRID = (60.0, 48.0, 40.0, 32.0, 24.0, 20.0, 16.0, *OMEGA_GRID)
OMEGA_GRIDS = {"hexa-sitl": OMEGA_GRID, "arducopter": FAST_OMEGA_GRID, "px4": FAST_OMEGA_GRID}
# Phase margin, degrees, as flown: designs on smoke-campaign models with 45-48° flew
# 10-12 points over their designed overshoot; those with 57° flew within 2.
PM_WANTED = 50.0
STEP_TOLERANCE = 10.0  # percentage points between the flown and the designed overshoot
FULL_CHECKS = 6  # candidates whose flown step is simulated before settling for the first
STEP_DEG_S = 20.0  # verification rate step, as the thesis's simulation test (Figure 6.3)
STEP_S = 1.5
#: Validation fit (simulation, %) a model needs before gains designed on it may fly: below
#: it the model is not the vehicle, and every check run on the model proves nothing.
MIN_FIT_PCT = 50.0
#: Designed step overshoot (%) above which the next model is tried. The dominant poles
#: promise 5 % (ζ = 0.7); the PID's zeros make 15-25 % of a good design. A plant whose
#: other poles and zeros push it past 30 % is one the −mα rule does not describe: an
#: ARX model of the smoke campaign with a spurious unstable pole designed 38 %, flew
#: 47 %, and its flown doublet fitted the design to 37 %.
DESIGNED_OS_MAX = 30.0
DOUBLET_PULSE_S = 0.5  # verification rate doublet: +20°/s, −20°/s, half a second each


@dataclass
class AxisTune:
    axis: str
    model: dict[str, Any]
    lam: complex | None = None
    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0
    params: dict[str, float] = field(default_factory=dict)
    margins: dict[str, float] = field(default_factory=dict)
    designed: dict[str, float] = field(default_factory=dict)
    flown: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    verified: dict[str, float] = field(default_factory=dict)
    closed_loop: dict[str, list[float]] = field(default_factory=dict)  # designed Gc (6.3)

    def as_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["lam"] = [self.lam.real, self.lam.imag] if self.lam is not None else None
        return d


def _metrics(m) -> dict[str, float]:
    return {"rise_s": m.rise_s, "overshoot_pct": m.overshoot_pct, "settling_s": m.settling_s}


def _grid_designs(
    plant: Plant,
    axis: str,
    loop: OnboardLoop,
    m: float,
    autopilot: str = "hexa-sitl",
    omega_max: float = math.inf,
):
    """Designs over the pole grid, fastest first (slower than ``omega_max`` rad/s), with
    gains the vehicle accepts, each with the controller that flies it (None: hexa-sitl's
    PID with ``loop``'s settings)."""
    target = design_plant(autopilot, plant, axis)
    for w0 in OMEGA_GRIDS[autopilot]:
        if w0 >= omega_max:
            continue
        for zeta in ZETAS:
            lam = complex(-zeta * w0, w0 * math.sqrt(1 - zeta**2))
            try:
                d = design(target, lam, m)
            except HexaError:
                continue
            if not all(math.isfinite(x) for x in (d.kp, d.ki, d.kd)) or d.kp <= 0:
                continue
            if autopilot == "hexa-sitl":
                if refusals(onboard_gains(d.kp, d.ki, d.kd, axis, tf=loop.tf, spw=loop.spw)):
                    continue  # gains the vehicle would refuse (outside its declared ranges)
                yield d, None
                continue
            ctl = controller_for(
                autopilot, d.kp, d.ki, d.kd, axis, rate_hz=loop.rate_hz, out_max=loop.out_max
            )
            if not ctl.refusals(axis):
                yield d, ctl


def tune_axis(
    axis: str,
    cont: Plant | Mapping[str, Any],
    loop: OnboardLoop,
    m: float = 3.0,
    omega_max: float = math.inf,
    autopilot: str = "hexa-sitl",
) -> AxisTune:
    """Dominant pole placement with the fastest pole pair on the grid that passes the
    checks (phase and gain margin as flown, flown step close to the design). ``cont``: an
    identified model's ``continuous`` (or its ``{"num", "den", "delay"}`` dict). Only pairs
    slower than ``omega_max`` (rad/s) are tried once a faster design was dropped.
    ``autopilot`` names the rate controller that flies the gains (hexa-sitl, arducopter,
    px4; :mod:`hexagcs.tune.controllers`); ``loop`` gives its rate and output limit (for
    ArduPilot and PX4 e.g. ``OnboardLoop(rate_hz=400, out_max=1)``), the step and the
    simulation rate."""
    plant = as_continuous(cont)
    result = AxisTune(axis=axis, model=plant.to_dict())
    # The fastest pair whose loop, as flown (discrete PID, hold, delay), keeps a phase
    # margin of PM_WANTED and whose flown step keeps the designed overshoot (within the
    # check's tolerance); failing that, the fastest with the margin, then the pair with the
    # largest flown margin. Gain margins are reported but not used to choose: an identified
    # plant with an unstable pole makes every stabilising loop conditionally stable
    # (negative GM), as (6.14) was. The flown margins are cheap (frequency domain); the
    # full check with its time simulation runs only on pairs that have the margin.
    best_pm: tuple[Any, float] | None = None  # largest flown margin seen
    first_ok = None  # fastest pair with the margin
    chosen = None
    screened = 0
    for d, ctl in _grid_designs(plant, axis, loop, m, autopilot, omega_max):
        try:
            pm = flown_margins(d, loop, ctl, plant).pm_deg
        except HexaError:
            continue
        if not math.isfinite(pm):
            continue
        if best_pm is None or pm > best_pm[1]:
            best_pm = ((d, ctl), pm)
        if pm < PM_WANTED:
            continue
        if first_ok is None:
            first_ok = (d, ctl)
        designed_os, flown_os = step_overshoots(d, loop, ctl, plant)
        screened += 1
        if abs(flown_os - designed_os) <= STEP_TOLERANCE:
            chosen = (d, ctl)
            break
        if screened >= FULL_CHECKS:
            break
    if chosen is None:
        chosen = first_ok if first_ok is not None else (best_pm[0] if best_pm else None)
    if chosen is None:
        result.warnings.append("no dominant pole pair on the grid gave gains the vehicle accepts")
        return result
    d, ctl = chosen
    rep = check(d, loop, axis=axis, controller=ctl, plant=plant)
    if ctl is None:
        params = onboard_gains(d.kp, d.ki, d.kd, axis, tf=loop.tf, spw=loop.spw).params()
    else:
        params = ctl.params(axis)
    mg = design_margins(d)
    result.lam = d.lam
    result.kp, result.ki, result.kd = float(d.kp), float(d.ki), float(d.kd)
    result.params = {k: float(v) for k, v in params.items()}
    result.margins = {
        "gm_db": mg.gm_db,
        "pm_deg": mg.pm_deg,
        "flown_gm_db": rep.flown_margins.gm_db,
        "flown_pm_deg": rep.flown_margins.pm_deg,
    }
    result.designed = _metrics(designed_step_metrics(d))
    result.flown = _metrics(rep.flown_step)
    result.warnings = list(rep.warnings)
    result.closed_loop = {"num": [float(x) for x in d.cl_num], "den": [float(x) for x in d.cl_den]}
    return result


M_GRID = (3.0, 2.0, 1.5)  # dominance factors, strictest first (the thesis used 2 for yaw)
FALLBACK_PROCESS_TYPES = ("P2DI", "P1DI")


def tune_from_models(axis: str, models: list, best, loop: OnboardLoop, omega_max: float = math.inf):
    """Tune on the best-fitting model; if no design is feasible there (e.g. a slow zero
    that a closed-loop pole cannot leave, so the −mα rule fails, §6.3), try the other
    identified models in order of validation fit, and only then relax m. ``omega_max``
    keeps only dominant poles slower than that (rad/s). Returns (tune, model used)."""
    ranked = [best] + sorted(
        (m for m in models if m is not best),
        key=lambda m: -(m.fit_sim if m.fit_sim is not None else -1e9),
    )
    fits = [m.fit_sim for m in ranked if m.fit_sim is not None and math.isfinite(m.fit_sim)]
    ranked = [m for m in ranked if m.fit_sim is not None and m.fit_sim >= MIN_FIT_PCT]
    if not ranked:
        top = f"{max(fits):.0f} %" if fits else "none"
        return (
            AxisTune(
                axis,
                {},
                warnings=[
                    f"not tuned: no model fits its validation data to {MIN_FIT_PCT:g} % "
                    f"(best {top}); the gains on the vehicle stay (fly a cleaner campaign: "
                    "see the campaign's warnings and events)"
                ],
            ),
            best,
        )
    plants = [(model, model.continuous) for model in ranked if model.continuous is not None]
    fallback = None  # the first feasible design
    with_margin = None  # the first with the phase margin but a wild designed step
    for m in M_GRID:
        for model, cont in plants:
            tu = tune_axis(axis, cont, loop, m, omega_max)
            if not tu.params:
                continue
            if m != M_GRID[0] or model is not best:
                tu.warnings.insert(
                    0,
                    f"designed on {model.name} with m = {m:g}: the best "
                    f"model ({best.name}) with m = 3 had no feasible design"
                    + ("" if with_margin is None else " within the overshoot bound"),
                )
            margin = tu.margins.get("flown_pm_deg", 0.0) >= PM_WANTED
            if margin and tu.designed.get("overshoot_pct", math.inf) <= DESIGNED_OS_MAX:
                return tu, model
            if margin and with_margin is None:
                with_margin = (tu, model)
            if fallback is None:
                fallback = (tu, model)
    chosen = with_margin or fallback
    if chosen is None:
        return AxisTune(axis, {}, warnings=["no identified model gave a feasible design"]), best
    tu = chosen[0]
    overshoot = tu.designed.get("overshoot_pct", math.inf)
    if not overshoot <= DESIGNED_OS_MAX:
        tu.warnings.append(
            f"designed overshoot {overshoot:.0f} % > {DESIGNED_OS_MAX:g} %: "
            "no model gave a calmer design"
        )
    return chosen


def _pause(sitl, stop: bool) -> None:
    """Freeze (SIGSTOP) or resume (SIGCONT) a local vehicle process; POSIX only."""
    proc = getattr(sitl, "proc", None)
    if proc is None or proc.poll() is not None or not hasattr(signal, "SIGSTOP"):
        return
    with contextlib.suppress(OSError):
        os.kill(proc.pid, signal.SIGSTOP if stop else signal.SIGCONT)


def ident_and_tune(axis: str, est, val, truth, loop: OnboardLoop):
    """Identify one axis and tune it; returns (tune, model used, summary row)."""
    from hexagcs.ident.modelfile import to_summary_dict
    from hexagcs.ident.pipeline import identify

    r = identify(est, validation=val, truth=truth)
    tu, used = tune_from_models(axis, r.models, r.best, loop)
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
            tu, used = tune_from_models(axis, [model], model, loop)
            if tu.params:
                tu.warnings.insert(
                    0, f"designed on {model.name}: no default model gave a feasible design"
                )
                break
    summ = to_summary_dict(used)
    row = {
        "structure": summ["structure"],
        "orders": summ["orders"],
        "fit_sim": summ.get("fit_sim"),
        "fit_pred": summ.get("fit_pred"),
        "truth": _truth_errors(r, used),
        "best_fit": r.best.name,
    }
    return tu, used, row


def verification_mission(axes: list[str], altitude: float = 5.0) -> Mission:
    """A rate step and a rate doublet on each axis, the angle loop stepped aside
    (SID_RATE_ONLY)."""
    parts = [
        "[mission]",
        'name = "verify"',
        'path = "onboard"',
        "rate_hz = 60",
        "angle_limit_deg = 25",
        "abort_angle_deg = 60",
        f"altitude_m = {altitude}",
        "settle_s = 2",
        "gap_s = 1.5",
        "seed = 7",
        "max_drift_m = 80",
        "[mission.params]",
        "SID_RATE_ONLY = 1",
    ]
    for ax in axes:
        parts += [
            "[[manoeuvre]]",
            f'name = "{ax}_step_up"',
            f'axis = "{ax}"',
            'input = "rate"',
            'signal = "step"',
            f"amplitude = {STEP_DEG_S}",
            f"duration_s = {STEP_S}",
            'use = "validation"',
            "[[manoeuvre]]",
            f'name = "{ax}_doublet"',
            f'axis = "{ax}"',
            'input = "rate"',
            'signal = "doublet"',
            f"amplitude = {STEP_DEG_S}",
            f"pulse_s = {DOUBLET_PULSE_S}",
            'use = "validation"',
        ]
    return parse_mission("\n".join(parts) + "\n", Path("verify.toml"))


def step_from_dataset(path: Path) -> dict[str, float]:
    """Rise time, overshoot and settling of a rate step from its dataset."""
    z = np.load(path)
    t, y, ref = z["t"], z["y"], z["ref"]
    on = np.flatnonzero(np.abs(ref) > 0.5 * np.max(np.abs(ref)))
    if on.size < 5:
        return {}
    a, b = on[0], on[-1]
    final = float(np.median(ref[a : b + 1]))
    tt = t[a : b + 1] - t[a]
    yy = y[a : b + 1]
    m = step_metrics(tt, yy * np.sign(final), abs(final))
    return _metrics(m)


def doublet_from_dataset(
    path: Path, closed_loop: dict[str, list[float]] | None = None
) -> dict[str, float]:
    """How a flown rate doublet followed its reference, and how well the design foretold it.

    ``peak_ratio`` is the largest measured rate over the doublet's amplitude (the reversal
    is a step of twice the amplitude: an overshooting loop peaks above 1). With the designed
    closed loop Gc(s) of (6.3) (``{"num", "den"}``), ``design_fit_pct`` is the fit (MATLAB's
    compare formula) of its response to the same reference, held between samples, to the
    measured rate: near 100 the loop flies as designed, far below it the model or the design
    is wrong. (The fit of the rate to the reference itself says little: a well-tuned loop
    lags a half-second pulse enough to score below zero.)
    """
    from hexagcs.ident.validate import fit_percent

    z = np.load(path)
    t, y, ref = z["t"], z["y"], z["ref"]
    amp = float(np.max(np.abs(ref)))
    if t.size < 10 or amp == 0.0:
        return {}
    out = {"peak_ratio": float(np.max(np.abs(y)) / amp)}
    if closed_loop:
        from scipy import signal as sps

        from hexagcs.ident.d2c import c2d_zoh

        b, f = c2d_zoh(closed_loop["num"], closed_loop["den"], 0.0, float(t[1] - t[0]))
        out["design_fit_pct"] = fit_percent(y, sps.lfilter(b, f, ref))
    return out


async def _upload(
    address: str, params: dict[str, float]
) -> tuple[dict[str, Any], dict[str, float]]:
    """Upload ``params``; returns the report and the values they replaced."""
    from hexagcs.vehicle import connect

    v = await connect(address, timeout=15.0)
    try:
        before = {name: await v.param.get(name) for name in params}
        report = await v.param.upload(params)
    finally:
        await v.close()
    if not report.ok:
        bad = "; ".join(f"{e.name}: {e.reason}" for e in report.refused)
        raise RefusedError(f"gains refused by the vehicle: {bad}")
    return report.as_dict(), before


async def _restore(address: str, params: dict[str, float]) -> bool:
    from hexagcs.vehicle import connect

    try:
        v = await connect(address, timeout=15.0)
        try:
            return (await v.param.upload(params)).ok
        finally:
            await v.close()
    except HexaError:
        return False


async def verify(
    address: str,
    axes: list[str],
    out: Path,
    designs: dict[str, dict[str, list[float]]] | None = None,
) -> dict[str, dict[str, float]]:
    """Fly a rate step and a rate doublet per axis and measure them from the log.

    ``designs`` maps an axis to its designed closed loop ``{"num", "den"}``; the doublet is
    then also scored against the design's prediction (``doublet_design_fit_pct``).
    """
    designs = designs or {}
    mission = verification_mission(axes)
    await run_campaign(mission, out, Options(address=address))
    results = {}
    for ax in axes:
        path = out / "datasets" / f"{ax}_step_up.npz"
        results[ax] = step_from_dataset(path) if path.exists() else {}
        path = out / "datasets" / f"{ax}_doublet.npz"
        if path.exists():
            results[ax].update(
                {f"doublet_{k}": v for k, v in doublet_from_dataset(path, designs.get(ax)).items()}
            )
    return results


def _loop_from(params: dict[str, float]) -> OnboardLoop:
    return OnboardLoop(
        rate_hz=params.get("SCHED_LOOP_HZ", 60.0), out_max=params.get("ATC_OUT_MAX", 100.0)
    )


def robust_check(
    tunes: dict[str, AxisTune],
    models: dict[str, Any],
    params: dict[str, float],
    loop: OnboardLoop,
    samples: int,
) -> dict[str, Any] | None:
    """The robust gate before upload (:func:`hexagcs.robust.gate.robust_gate`): designs that
    fail on the drawn vehicles are replaced by slower ones, or dropped. Returns its record,
    or None when it was not run (``samples`` 0, or a vehicle whose flight software the
    simulator does not fly)."""
    from hexagcs.robust.gains import sim_params
    from hexagcs.robust.gate import robust_gate

    base = sim_params(params)
    if samples <= 0 or base is None:
        return None

    def retune(axis: str, omega_max: float) -> AxisTune:
        model = models[axis]
        return tune_from_models(axis, [model], model, loop, omega_max)[0]

    return robust_gate(tunes, base, retune, samples=samples, jobs=1).as_dict()


async def autotune(
    mission: Mission,
    out: Path,
    address: str | None = None,
    progress=None,
    robust_samples: int = 200,
) -> dict[str, Any]:
    """Run the whole chain; returns the summary also written to ``out/autotune.json``."""
    from hexagcs.ident.datafiles import read_campaign
    from hexagcs.ident.modelfile import save_model
    from hexagcs.localsitl import LocalSitl

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    timings: dict[str, float] = {}
    sitl = None
    if address is None:
        sitl = LocalSitl(speedup="max", state_dir=out / "vehicle", seed=mission.seed)
        sitl.start()
        address = await sitl.wait_ready()
    try:
        camp = await run_campaign(
            mission,
            out / "campaign",
            Options(address=address, progress=progress, sim_truth=sitl is not None),
        )
        timings["campaign_s"] = time.monotonic() - t0
        params = camp.manifest.get("parameters", {})
        t1 = time.monotonic()
        data, truths = await asyncio.to_thread(read_campaign, out / "campaign")
        # A local vehicle at --speedup max simulates flat out even on the ground, taking a
        # core that identification needs; it is frozen until the gains go up.
        _pause(sitl, True)
        tunes: dict[str, AxisTune] = {}
        used_models: dict[str, Any] = {}
        ident_rows = {}
        loop = _loop_from(params)
        # One process per axis, even on fewer cores: identification and tuning are
        # CPU-bound and independent, and an axis that needs the fallback models takes twice
        # as long as the others.
        with cpu_pool(len(data), one_each=True, preload=(*PRELOAD, __name__)) as pool:
            loop_ = asyncio.get_running_loop()
            jobs = {
                ax: loop_.run_in_executor(pool, ident_and_tune, ax, est, val, truths.get(ax), loop)
                for ax, (est, val) in data.items()
            }
            for ax, job in jobs.items():
                tu, used, row = await job
                used_models[ax] = used
                save_model(out / "models" / f"{ax}.json", used)
                ident_rows[ax] = row
                tunes[ax] = tu
        timings["ident_tune_s"] = time.monotonic() - t1
        t_gate = time.monotonic()
        gate = await asyncio.to_thread(
            robust_check, tunes, used_models, params, loop, robust_samples
        )
        timings["robust_s"] = time.monotonic() - t_gate
        _pause(sitl, False)
        gains = {}
        for tu in tunes.values():
            gains.update(tu.params)
        comments = [f"hexagcs autotune of {mission.name}"]
        for tu in tunes.values():
            if tu.lam is not None:
                comments.append(
                    f"{tu.axis}: lambda = {tu.lam.real:.3g}{tu.lam.imag:+.3g}j, KP {tu.kp:.4g} "
                    f"KI {tu.ki:.4g} KD {tu.kd:.4g}, PM {tu.margins['flown_pm_deg']:.0f} deg"
                )
        paramfile.save(out / "gains.param", gains, comments=tuple(comments))
        upload, before = await _upload(address, gains) if gains else ({"ok": True}, {})
        paramfile.save(out / "previous.param", before, comments=("gains before autotune",))
        t2 = time.monotonic()
        axes = [ax for ax, tu in tunes.items() if tu.params]
        designs = {ax: tunes[ax].closed_loop for ax in axes}
        try:
            verified = await verify(address, axes, out / "verify", designs) if axes else {}
        except HexaError as exc:
            # The new gains did not fly: put the old ones back before anyone flies again.
            restored = await _restore(address, before)
            raise HexaError(
                f"verification failed with the new gains ({exc}); "
                + (
                    "the previous gains are back on the vehicle"
                    if restored
                    else f"restoring the previous gains failed: upload {out / 'previous.param'}"
                )
            ) from exc
        timings["verify_s"] = time.monotonic() - t2
        for ax, m in verified.items():
            tunes[ax].verified = m
    finally:
        if sitl is not None:
            _pause(sitl, False)
            await asyncio.to_thread(sitl.stop)
    timings["wall_s"] = time.monotonic() - t0
    summary = {
        "mission": mission.name,
        "ident": ident_rows,
        "axes": {ax: tu.as_dict() for ax, tu in tunes.items()},
        "upload": upload,
        "robust": gate,
        "timings": {k: round(v, 2) for k, v in timings.items()},
    }
    atomic_write_text(out / "autotune.json", jsontext.dumps(summary, indent=1) + "\n")
    write_report(summary, out)
    return summary


def _truth_errors(result, model) -> dict[str, float] | None:
    cmp = result.truth.get(model.name)
    if cmp is None:
        return None
    return {
        "max_mag_err_db": float(np.max(np.abs(cmp.mag_err_db))),
        "max_phase_err_deg": float(np.max(np.abs(cmp.phase_err_deg))),
    }


def robust_lines(gate: dict[str, Any] | None) -> list[str]:
    """The report's account of the robust gate: what was checked, what was dropped."""
    if not gate:
        return ["", "Robust check: not run (no drawn vehicles, or not a hexa-sitl vehicle)."]
    c = gate["criteria"]
    lines = [
        "",
        f"Robust check before upload: {gate['samples']} drawn vehicles (seed {gate['seed']}, "
        f"{c['spread']}), wanted {c['min_share'] * 100:g} % passing: stable, peak attitude "
        f"under {c['abort_angle_deg']:g}°, step overshoot at most the design's + "
        f"{c['overshoot_margin_pts']:g} points. "
        + ("The uploaded designs hold." if gate["holds"] else "Nothing that failed went up."),
        "",
    ]
    for i, a in enumerate(gate["attempts"], 1):
        lo, hi = a["failure_rate_ci"]
        lines.append(
            f"- attempt {i}: {', '.join(a['axes'])}: {a['pass_share'] * 100:.1f} % passed "
            f"(failure rate {lo * 100:.1f}–{hi * 100:.1f} %, {a['unstable']} unstable)"
            + ("" if a["holds"] else f"; dropped: {', '.join(a.get('dropped', {})) or '–'}")
        )
    return lines


def write_report(summary: dict[str, Any], out: Path) -> Path:
    """One Markdown page: models, designs, checks and verification side by side."""
    lines = [f"# Autotune report: {summary['mission']}", ""]
    t = summary["timings"]
    lines += [
        f"Campaign {t.get('campaign_s', 0):.1f} s, identification and tuning "
        f"{t.get('ident_tune_s', 0):.1f} s, verification {t.get('verify_s', 0):.1f} s; "
        f"{t.get('wall_s', 0):.1f} s in all.",
        "",
    ]
    lines += [
        "| axis | model | fit sim % | vs truth (dB / °) | λ | KP | KI | KD | PM flown ° |"
        " designed rise s / overshoot % | verified rise s / overshoot % |"
        " doublet: peak / reference, design's fit % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ax, a in summary["axes"].items():
        idr = summary["ident"].get(ax, {})
        tr = idr.get("truth") or {}
        lam = a.get("lam")
        d, v = a.get("designed", {}), a.get("verified", {})

        def f(x, p=3):
            return (
                "–"
                if x is None or (isinstance(x, float) and not math.isfinite(x))
                else f"{x:.{p}g}"
            )

        lines.append(
            f"| {ax} | {idr.get('structure', '?')} {idr.get('orders', '')} | "
            f"{f(idr.get('fit_sim'))} | {f(tr.get('max_mag_err_db'))} / "
            f"{f(tr.get('max_phase_err_deg'))} | "
            f"{'–' if lam is None else f'{lam[0]:.3g}{lam[1]:+.3g}j'} | {f(a.get('kp'), 4)} | "
            f"{f(a.get('ki'), 4)} | {f(a.get('kd'), 4)} | "
            f"{f(a.get('margins', {}).get('flown_pm_deg'))} | {f(d.get('rise_s'))} / "
            f"{f(d.get('overshoot_pct'))} | {f(v.get('rise_s'))} / {f(v.get('overshoot_pct'))} | "
            f"{f(v.get('doublet_peak_ratio'))}, {f(v.get('doublet_design_fit_pct'))} |"
        )
    lines.append("")
    for ax, a in summary["axes"].items():
        for w in a.get("warnings", []):
            lines.append(f"- **{ax}**: {w}")
    lines += robust_lines(summary.get("robust"))
    lines += [
        "",
        "Gains: `gains.param` (upload with `hexagcs params upload gains.param`); "
        "models: `models/`; campaign: `campaign/`; verification flight: `verify/`.",
        "",
    ]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
