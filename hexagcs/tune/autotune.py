"""The whole loop: campaign → log → identification → tuning → upload → verification.

``hexagcs autotune MISSION --out DIR`` flies the mission's identification campaign, fits
rate models per axis and designs PID gains by dominant pole placement (chapter 6) through
:mod:`hexagcs.tune.pipeline`, which chooses the fastest dominant poles that pass the
reality checks (the thesis picked them by hand and its gains failed in flight, §6.3.4),
uploads them, flies rate steps to verify them and writes one report. ``hexagcs verify``
flies only the verification.

What differs per autopilot comes from its profile (:mod:`hexagcs.autopilots`): the model
of its rate controller and what that controller keeps besides P, I and D, its loop rate
and output limit, and how a verification flight flies a rate step (hexa-sitl: its System
ID mode; ArduCopter: the sticks in ACRO).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np

from hexagcs import jsontext, paramfile
from hexagcs.autopilots import Profile, manifest_profile
from hexagcs.campaigns.datasets import longest_unrecorded_s
from hexagcs.campaigns.hold import changed_since, holding
from hexagcs.campaigns.mission import Mission, parse_mission
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.errors import HexaError, RefusedError, VehicleBusyError
from hexagcs.tune.advice import advise, design_response, design_vs_flight
from hexagcs.tune.analysis import step_metrics
from hexagcs.tune.autotune_report import write_report
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.pipeline import (  # noqa: F401  (the pipeline's names, as autotune's)
    DEFAULT_M,
    DESIGNED_OS_MAX,
    MIN_FIT_PCT,
    PM_WANTED,
    AxisTune,
    ident_and_tune,
    step_summary,
    tune_axis,
    tune_dataset_axis,
    tune_from_models,
)
from hexagcs.uploads import refuse_partial_upload
from hexagcs.workers import PRELOAD, cpu_pool
from sitl.fileio import atomic_write_text

STEP_DEG_S = 20.0  # verification rate step, as the thesis's simulation test (Figure 6.3)
STEP_S = 1.5
DOUBLET_PULSE_S = 0.5  # verification rate doublet: +20°/s, −20°/s, half a second each
#: A rate step's rise and overshoot are read from the log only where it kept its records;
#: across a hole the dataset is a straight line. A hole in the transient longer than this
#: share of the rise measured hides the step's shape: the step is flown again.
STEP_GAP_SHARE = 0.25
#: Times a step whose transient the log dropped is flown again before it is reported as
#: it is, with a warning. (ArduCopter's SITL far faster than real time, and SD cards too
#: slow for what is logged, drop stretches of tens of milliseconds.)
STEP_REFLIGHTS = 2


def _pause(sitl, stop: bool) -> None:
    """Freeze (SIGSTOP) or resume (SIGCONT) a local vehicle process; POSIX only."""
    proc = getattr(sitl, "proc", None)
    if proc is None or proc.poll() is not None or not hasattr(signal, "SIGSTOP"):
        return
    with contextlib.suppress(OSError):
        os.kill(proc.pid, signal.SIGSTOP if stop else signal.SIGCONT)


def verification_mission(
    axes: list[str],
    profile: Profile,
    altitude: float = 5.0,
    doublets: bool = True,
) -> Mission:
    """A rate step and (unless not ``doublets``) a rate doublet on each axis, flown as the
    autopilot's ``profile`` can: hexa-sitl's System ID mode with the angle loop stepped
    aside (SID_RATE_ONLY), ArduCopter's sticks in ACRO."""
    parts = [
        "[mission]",
        'name = "verify"',
        f'path = "{profile.verify_path}"',
        f"rate_hz = {profile.verify_rate_hz:g}",
        "angle_limit_deg = 25",
        "abort_angle_deg = 60",
        f"altitude_m = {altitude}",
        "settle_s = 2",
        "gap_s = 1.5",
        "seed = 7",
        "max_drift_m = 80",
        "[mission.params]",
        *(f"{k} = {v:g}" for k, v in profile.verify_params.items()),
    ]
    for ax in axes:
        parts += [
            "[[manoeuvre]]",
            f'name = "{ax}_step_up"',
            f'axis = "{ax}"',
            'input = "rate"',
            'signal = "step"',
            f"amplitude = {STEP_DEG_S}",
            f"duration_s = {profile.verify_step_s.get(ax, STEP_S):g}",
            'use = "validation"',
        ]
        if not doublets:
            continue
        parts += [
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


def step_from_dataset(
    path: Path,
    closed_loop: dict[str, list[float]] | None = None,
    amplitude: float | None = None,
) -> dict[str, float]:
    """Rise time, overshoot and settling of a rate step from its dataset.

    As MATLAB's ``stepinfo`` with ``yinit``, the step is measured from the rate the vehicle
    had when its target started to move to the target's median over the step: a vehicle
    still turning at a few degrees a second when the stick moved would otherwise seem to
    rise slower (turning with the step) or faster (against it). ``peak_s`` is the time of
    the peak from the target's start.

    ``log_gap_s`` is the longest stretch without log records from just before the step
    to its peak (after the 90 % crossing): the part that rise and overshoot are read from.
    It is infinite when the record starts inside the step with the rate already past 10 %
    of it: the log dropped its start (a window snapped to the logged excitation then begins
    after the hole).
    """
    z = np.load(path)
    recorded = z["recorded"] if "recorded" in z.files else None
    return step_from_record(z["t"], z["y"], z["ref"], recorded, closed_loop, amplitude)


def step_samples(ref: np.ndarray, amplitude: float | None = None) -> np.ndarray:
    """Indices of the step in a record of its target ``ref``: where |ref| is above half of
    its largest value, or, given the step's ``amplitude`` (rad/s, signed), the first run of
    samples where the target is beyond half of it in its direction. What the vehicle does
    after the step then stays out: ArduCopter's hover mode levels the tilt a held ACRO step
    leaves with a rate target of the other sign and several times the step (−70°/s after a
    20°/s pitch step), which a record that runs on past the step holds."""
    ref = np.asarray(ref, dtype=float)
    if amplitude is None or amplitude == 0.0:
        return np.flatnonzero(np.abs(ref) > 0.5 * np.max(np.abs(ref)))
    above = np.sign(amplitude) * ref > 0.5 * abs(amplitude)
    if not np.any(above):
        return np.zeros(0, dtype=int)
    first = int(np.argmax(above))
    after = np.flatnonzero(~above[first:])
    end = first + int(after[0]) if after.size else ref.size
    return np.arange(first, end)


def step_from_record(
    t: np.ndarray,
    y: np.ndarray,
    ref: np.ndarray,
    recorded: np.ndarray | None = None,
    closed_loop: dict[str, list[float]] | None = None,
    amplitude: float | None = None,
) -> dict[str, float]:
    """:func:`step_from_dataset` on arrays: the time ``t`` (s, uniform), the rate ``y`` and
    the rate loop's target ``ref`` (rad/s), ``recorded`` 1 where the log had its records
    (default everywhere), ``amplitude`` the step commanded (rad/s; the step is then the
    samples :func:`step_samples` finds for it). The verification's flown step and the step
    the tuner predicts for it (:func:`predicted_step`) are measured by this one function."""
    on = step_samples(ref, amplitude)
    if on.size < 5:
        return {}
    half, b = on[0], on[-1]
    final = float(np.median(ref[half : b + 1]))
    # where the target leaves its value before the step (the start of the record when the
    # record starts inside the step)
    moved = np.flatnonzero(np.abs(ref[: half + 1] - ref[0]) > 0.05 * abs(final - ref[0]))
    a = max(int(moved[0]) - 1, 0) if moved.size else 0
    y0 = float(y[a])
    size = final - y0
    if size == 0.0:
        return {}
    tt = t[a : b + 1] - t[a]
    yy = (y[a : b + 1] - y0) / size  # 0 at the start, 1 at the target
    out = step_summary(step_metrics(tt, yy, 1.0))
    recorded = np.ones(len(t)) if recorded is None else recorded
    crossed = np.flatnonzero(yy >= 0.9)
    peak = int(np.argmax(yy))
    out["peak_s"] = float(tt[peak])
    end = a + max(peak, int(crossed[0]) if crossed.size else len(yy) - 1)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    out["log_gap_s"] = longest_unrecorded_s(recorded[max(a - 1, 0) : end + 2], dt)
    if not moved.size and abs(y[0]) >= 0.1 * abs(final):
        out["log_gap_s"] = math.inf
    if closed_loop:
        # Like with like: the design flown on the target the vehicle's rate loop was
        # given (ArduCopter shapes the stick's step and adds its angle loop's correction),
        # measured the same way as the flight.
        pred = design_response(closed_loop, t, ref, start=y0)
        p = step_summary(step_metrics(tt, (pred[a : b + 1] - y0) / size, 1.0))
        out["designed_on_target_rise_s"] = p["rise_s"]
        out["designed_on_target_overshoot_pct"] = p["overshoot_pct"]
    return out


def predicted_step(tu: AxisTune, profile: Profile, params: dict[str, float]) -> dict[str, float]:
    """The verification's rate step on ``tu``'s axis as the tuner predicts it: the gains'
    discrete controller (``tu.controller``) against the identified model, driven as the
    vehicle's verification drives its rate loop (the profile's
    :meth:`~hexagcs.autopilots.base.LoopModel.verification_step`; ``params``: the vehicle's
    parameters with the new ones), measured by :func:`step_from_record` as the flight is.
    Empty without a controller or a model."""
    from hexagcs.continuous import as_continuous

    model = profile.loop_model()
    if tu.controller is None or not tu.plant or model is None:
        return {}
    rec = model.verification_step(
        as_continuous(tu.plant),
        tu.controller,
        params,
        tu.axis,
        math.radians(STEP_DEG_S),
        profile.verify_step_s.get(tu.axis, STEP_S),
    )
    out = step_from_record(rec["t"], rec["y"], rec["ref"], amplitude=math.radians(STEP_DEG_S))
    out.pop("log_gap_s", None)
    return out


class VerificationError(HexaError):
    """The verification flights measured nothing for an axis: its gains are not verified."""


def step_measured(step: dict[str, float]) -> bool:
    """True when a verification step gave a rise and an overshoot (finite numbers): a step
    with no dataset, or one whose logged rate never crossed 90 % of its target, measured
    nothing, and has not verified the gains."""
    return all(
        isinstance(step.get(k), float | int) and math.isfinite(step[k])
        for k in ("rise_s", "overshoot_pct")
    )


def step_hidden_by_log_gap(step: dict[str, float]) -> bool:
    """True when the log dropped more of a measured step's transient than
    :data:`STEP_GAP_SHARE` of its time scale (its rise, or for a step that never reached
    90 % the time to its peak): its rise and overshoot are not what was flown."""
    gap = step.get("log_gap_s", 0.0)
    scale = min(step.get("rise_s", math.inf), step.get("peak_s", math.inf))
    return gap == math.inf or (gap > 0.0 and not gap <= STEP_GAP_SHARE * scale)


def _gap_warning(axis: str, step: dict[str, float], flights: int) -> str:
    gap = step["log_gap_s"]
    what = f"{gap * 1000:.0f} ms of records in" if math.isfinite(gap) else "the start of"
    return (
        f"{axis}: the log dropped {what} the rate step's rise in each of {flights} flights; "
        "its rise and overshoot are not what was flown (on a SITL run it slower; on a "
        "vehicle log fewer messages or raise LOG_FILE_BUFSIZE)"
    )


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
        out["design_fit_pct"] = fit_percent(y, design_response(closed_loop, t, ref))
    return out


async def _upload(
    address: str,
    params: dict[str, float],
    out: Path,
    keep_previous: bool = False,
    first: dict[str, float] | None = None,
) -> tuple[dict[str, Any], dict[str, float]]:
    """Upload ``params``; returns the report and the values they replaced.

    ``first``: parameters set before the others because they make them visible (a notch's
    ENABLE); their previous values come last in ``previous.param``, so that putting the
    values back hides the others only after they are back.

    The values replaced are on disk (``out/previous.param``, with the record of the upload,
    :func:`hexagcs.uploads.begin`) before the first PARAM_SET, so a ground station killed
    half-way leaves what a later run needs to notice and undo it. An upload the vehicle
    refused in part is undone. ``keep_previous``: an existing ``previous.param`` (an
    interrupted run's, which came before its upload) wins over what the vehicle has now.
    """
    from hexagcs import uploads
    from hexagcs.vehicle import connect

    v = await connect(address, timeout=15.0)
    first = dict(first or {})
    try:
        key = uploads.vehicle_key(v.target_system, v.target_component)
        shown = {name: await v.param.get(name) for name in first}
        if first:
            uploads.begin(out, key, shown, first, "gains before autotune")
            if not (await v.param.upload(first)).ok:
                await v.param.upload(shown)
                raise RefusedError(f"{', '.join(first)} refused by the vehicle: nothing changed")
        before = {name: await v.param.get(name) for name in params if name not in first}
        before |= shown
        if keep_previous and (out / "previous.param").exists():
            before = {**before, **paramfile.load(out / "previous.param")}
        uploads.begin(out, key, before, params, "gains before autotune")
        report = await v.param.upload(params)
        if report.ok:
            uploads.finish(out)
        else:
            undone = (await v.param.upload(before)).ok
            if undone:
                uploads.finish(out, "restored")
    finally:
        await v.close()
    if not report.ok:
        bad = "; ".join(f"{e.name}: {e.reason}" for e in report.refused)
        back = (
            "the previous gains are back"
            if undone
            else f"restoring failed: {uploads.restore_command({'dir': out}, address)}"
        )
        raise RefusedError(f"gains refused by the vehicle: {bad}; {back}")
    return report.as_dict(), before


async def _check_as_left(
    address: str, manifest: dict[str, Any], expected: dict[str, float], before: str
) -> None:
    """Refuse (exit 8) when the vehicle is no longer as the campaign left it
    (:func:`hexagcs.campaigns.hold.changed_since`): another ground station flew or retuned it."""
    from hexagcs.vehicle import connect

    v = await connect(address, timeout=15.0)
    try:
        why = await changed_since(v, manifest, expected)
    finally:
        await v.close()
    if why:
        raise VehicleBusyError(
            f"before {before}: the vehicle is not as the campaign left it ({why}); another "
            "ground station had it: nothing was changed, run the autotune again"
        )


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


async def upload_and_verify(
    address: str,
    gains: dict[str, float],
    out: Path,
    axes: list[str],
    designs: dict[str, dict[str, list[float]]],
    profile: Profile | None,
    flown: dict[str, float] | None = None,
    *,
    manifest: dict[str, Any] | None = None,
    flown_params: dict[str, float] | None = None,
    resume: bool = False,
    gyro_log: bool = False,
) -> tuple[dict[str, Any], dict[str, dict[str, float]]]:
    """Upload ``gains`` (:func:`_upload`) and :func:`verify` ``axes`` with them; the
    upload's report and the verification. A verification that fails (a safety abort, a
    lost link, a step that measured nothing) puts the previous gains back before the
    error is raised.

    With the campaign's ``manifest``, the vehicle must still be as the campaign left it
    (``flown_params``: the gains it flew with) before the upload, and carry ``gains``
    before the verification (:func:`_check_as_left`). ``resume``: an interrupted run's
    ``previous.param`` holds the gains from before any upload and is kept, and its
    verification is moved aside.
    """
    if manifest is not None:
        await _check_as_left(address, manifest, flown_params or {}, "uploading gains")
    first = None
    if gyro_log and profile is not None:
        from hexagcs.tune.autotune_filters import enabling

        first = await enabling(address, profile, gains)
    upload, before = (
        await _upload(address, gains, out, keep_previous=resume, first=first)
        if gains
        else ({"ok": True}, {})
    )
    if gyro_log and profile is not None and gains:
        from hexagcs.tune.autotune_filters import reboot_if_needed

        upload["reboot"] = await reboot_if_needed(address, profile, before, gains)
    if resume:
        _keep_interrupted(out / "verify")
    if manifest is not None:
        await _check_as_left(address, manifest, gains, "verifying")
    try:
        verified = (
            await verify(address, axes, out / "verify", designs, profile, flown, gyro_log)
            if axes
            else {}
        )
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
    return upload, verified


async def vehicle_profile(address: str) -> Profile:
    """The autopilot profile of the vehicle at ``address`` (one short connection)."""
    from hexagcs.vehicle import connect

    v = await connect(address, timeout=15.0)
    try:
        return v.profile
    finally:
        await v.close()


async def verify(
    address: str,
    axes: list[str],
    out: Path,
    designs: dict[str, dict[str, list[float]]] | None = None,
    profile: Profile | None = None,
    flight: dict[str, float] | None = None,
    gyro_log: bool = False,
) -> dict[str, dict[str, float]]:
    """Fly a rate step and a rate doublet per axis and measure them from the log.
    ``gyro_log``: log the gyro fast too (what the filters did, ``autotune --filters``).

    ``designs`` maps an axis to its designed closed loop ``{"num", "den"}``; the doublet is
    then also scored against the design's prediction (``doublet_design_fit_pct``).
    ``profile`` is the vehicle's autopilot (asked from the vehicle when None); ``flight``,
    when given, receives the flights' armed time (``flight_s``, vehicle seconds).

    A step whose rise the log dropped (:func:`step_hidden_by_log_gap`) is flown again, up to
    :data:`STEP_REFLIGHTS` times, and the flight whose log kept most of it is measured:
    each axis says how many flights its step took (``step_flights``), which dataset was
    measured (``step_dataset``, under ``out``), the longest hole in its transient
    (``log_gap_s``) and, when every flight lost it, a ``warning``.
    """
    designs = designs or {}
    if profile is None:
        profile = await vehicle_profile(address)
    mission = verification_mission(axes, profile)
    if gyro_log:
        mission = dataclasses.replace(mission, fast_gyro_log=True)
    camp = await run_campaign(mission, out, Options(address=address))
    flight_s = float(camp.sim_s)
    results = {}
    for ax in axes:
        path = out / "datasets" / f"{ax}_step_up.npz"
        results[ax] = (
            step_from_dataset(path, designs.get(ax), math.radians(STEP_DEG_S))
            if path.exists()
            else {}
        )
        if results[ax]:
            results[ax].update(step_dataset=str(path.relative_to(out)), step_flights=1)
        path = out / "datasets" / f"{ax}_doublet.npz"
        if path.exists():
            results[ax].update(
                {f"doublet_{k}": v for k, v in doublet_from_dataset(path, designs.get(ax)).items()}
            )
    # Steps whose rise fell in a hole of the log, or that measured no rise at all, are
    # flown again (steps only), and the best-logged flight of each is kept.
    for ax in axes:
        results[ax].setdefault("step_flights", 1)
    for n in range(1, STEP_REFLIGHTS + 1):
        again = [
            ax
            for ax in axes
            if not step_measured(results[ax])
            or (results[ax] and step_hidden_by_log_gap(results[ax]))
        ]
        if not again:
            break
        where = out / f"step-again-{n}"
        steps = verification_mission(again, profile, doublets=False)
        flight_s += float((await run_campaign(steps, where, Options(address=address))).sim_s)
        for ax in again:
            path = where / "datasets" / f"{ax}_step_up.npz"
            step = (
                step_from_dataset(path, designs.get(ax), math.radians(STEP_DEG_S))
                if path.exists()
                else {}
            )
            r = results[ax]
            r["step_flights"] += 1
            better = step_measured(step) and (
                not step_measured(r) or step["log_gap_s"] < r["log_gap_s"]
            )
            if better:
                r.update(step, step_dataset=str(path.relative_to(out)))
    unmeasured = [ax for ax in axes if not step_measured(results[ax])]
    if unmeasured:
        raise VerificationError(
            "; ".join(
                f"{ax}: the rate step measured no rise in {results[ax]['step_flights']} "
                "flight(s) (no record of it, or the rate never reached 90 % of the target "
                "in the log): not verified"
                for ax in unmeasured
            )
        )
    for ax in axes:
        r = results[ax]
        if step_hidden_by_log_gap(r):
            r["warning"] = _gap_warning(ax, r, r["step_flights"])
    if flight is not None:
        flight["flight_s"] = flight_s
    return results


def robust_check(
    tunes: dict[str, AxisTune],
    models: dict[str, Any],
    params: dict[str, float],
    loop: OnboardLoop,
    samples: int,
) -> dict[str, Any] | None:
    """The robust gate before upload (:func:`hexagcs.robust.gate.robust_gate`): designs that
    fail on the drawn vehicles are replaced by the fallback design of the axis that flies
    best on them (any identified model, any pole pair that passes the checks), or dropped.
    Returns its record, or None when it was not run (``samples`` 0, or a vehicle whose
    flight software the simulator does not fly: its loop model, ``loop.autopilot``, is not
    the simulated vehicle's, or its parameters are not the simulator's)."""
    from hexagcs.autopilots.loops import loop_model
    from hexagcs.robust.gains import flies, sim_params
    from hexagcs.robust.gate import robust_gate
    from hexagcs.tune.pipeline import DEFAULT_M, checked_fallback, fallback_designs

    model = loop_model(loop.autopilot)
    if samples <= 0 or not flies(model):
        return None
    base = sim_params(params)
    if base is None:
        return None
    m = {ax: tu.m or DEFAULT_M for ax, tu in tunes.items()}
    source = {
        ax: tu.source.models if tu.source is not None else [models[ax]] for ax, tu in tunes.items()
    }

    def candidates(axis: str):
        return fallback_designs(axis, source[axis], loop, m[axis])

    def confirm(tu: AxisTune):
        return checked_fallback(tu, loop)

    record = robust_gate(
        tunes, base, candidates, samples=samples, jobs=1, confirm=confirm, loop_model=model
    )
    return record.as_dict()


async def autotune(
    mission: Mission,
    out: Path,
    address: str | None = None,
    progress=None,
    robust_samples: int | None = None,
    resume: bool = False,
    filters: bool = False,
) -> dict[str, Any]:
    """Run the whole chain; returns the summary also written to ``out/autotune.json``.

    ``filters``: log the gyro fast on the identification flight, design the gyro filters
    with the gains from it, upload both and measure what the filters did on the
    verification flight (:mod:`hexagcs.tune.autotune_filters`; ``summary["filters"]``).

    ``robust_samples``: drawn vehicles the designs must hold on before upload (default
    :data:`hexagcs.robust.gate.GATE_SAMPLES`; 0 switches the gate off). ``resume``
    continues an interrupted run in ``out``: its campaign as ``campaign run --resume``
    does, then everything after it again, the verification in a new directory (one left
    by the interrupted run is kept beside it, as ``verify.interruptedN``).
    """
    from hexagcs.ident.datafiles import read_campaign
    from hexagcs.ident.modelfile import save_model
    from hexagcs.localsitl import LocalSitl
    from hexagcs.robust.gate import GATE_SAMPLES

    if robust_samples is None:
        robust_samples = GATE_SAMPLES
    if filters:
        mission = dataclasses.replace(mission, fast_gyro_log=True)
    filter_summary: dict[str, Any] = {}
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    timings: dict[str, float] = {}
    hold = contextlib.AsyncExitStack()  # the link kept while identifying
    sitl = None
    if address is None:
        sitl = LocalSitl(speedup="max", state_dir=out / "vehicle", seed=mission.seed)
        sitl.start()
        address = await sitl.wait_ready()
    else:
        # Gains before autotune are only the vehicle's own when no upload was left
        # half-done on it.
        await refuse_partial_upload(address)
    try:
        camp = await run_campaign(
            mission,
            out / "campaign",
            Options(address=address, progress=progress, sim_truth=sitl is not None, resume=resume),
        )
        timings["campaign_s"] = time.monotonic() - t0
        params = camp.manifest.get("parameters", {})
        profile = manifest_profile(camp.manifest)
        if profile.loop_model() is None:
            raise RefusedError(
                f"hexagcs has no model of {profile.name}'s rate controller: nothing to tune"
            )
        timings["campaign_flight_s"] = float(camp.sim_s)
        t1 = time.monotonic()
        # The vehicle stays held (link and heartbeat up) while it is identified and tuned
        # on the ground: another hexagcs hears this one and leaves it alone.
        if sitl is None:
            await hold.enter_async_context(holding(address))
        data, truths = await asyncio.to_thread(read_campaign, out / "campaign")
        # A local vehicle at --speedup max simulates flat out even on the ground, taking a
        # core that identification needs; it is frozen until the gains go up.
        _pause(sitl, True)
        tunes: dict[str, AxisTune] = {}
        used_models: dict[str, Any] = {}
        ident_rows = {}
        loop = profile.logged_loop(
            profile.tuning_loop(params),
            [1.0 / est.hold_ts for est, _ in data.values() if est.hold_ts > 0],
        )
        # One process per axis, even on fewer cores: identification and tuning are
        # CPU-bound and independent, and an axis that needs the fallback models takes twice
        # as long as the others.
        with cpu_pool(len(data), one_each=True, preload=(*PRELOAD, __name__)) as pool:
            loop_ = asyncio.get_running_loop()
            jobs = {
                ax: loop_.run_in_executor(
                    pool,
                    tune_dataset_axis,
                    ax,
                    est,
                    val,
                    truths.get(ax),
                    profile,
                    params,
                    None,
                    DEFAULT_M,
                    loop,
                )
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
        await hold.aclose()
        gains = {}
        if filters:
            t_f = time.monotonic()
            try:
                filter_gains, filter_summary = await asyncio.to_thread(
                    design_filters, out, profile, params, tunes, used_models, loop
                )
                gains.update(filter_gains)
            except HexaError as exc:
                # the gains are still designed; the filters stay as they are, and why
                filter_summary = {"error": f"filters not designed: {exc}"}
            timings["filters_s"] = time.monotonic() - t_f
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
        flown_params = {n: params[n] for n in gains if n in params}
        for tu in tunes.values():
            if tu.params:
                tu.predicted = predicted_step(tu, profile, {**params, **gains})
        t2 = time.monotonic()
        axes = [ax for ax, tu in tunes.items() if tu.params]
        designs = {ax: tunes[ax].closed_loop for ax in axes}
        flown: dict[str, float] = {}
        upload, verified = await upload_and_verify(
            address,
            gains,
            out,
            axes,
            designs,
            profile,
            flown,
            manifest=camp.manifest,
            flown_params=flown_params,
            resume=resume,
            gyro_log=filters,
        )
        timings["verify_s"] = time.monotonic() - t2
        if filters:
            filter_summary["verified"] = await asyncio.to_thread(
                measure_filters, out / "verify", profile, gains, tunes
            )
        if "flight_s" in flown:
            timings["verify_flight_s"] = flown["flight_s"]
        for ax, m in verified.items():
            tunes[ax].verified = m
    finally:
        await hold.aclose()
        if sitl is not None:
            _pause(sitl, False)
            await asyncio.to_thread(sitl.stop)
    timings["wall_s"] = time.monotonic() - t0
    summary = {
        "mission": mission.name,
        "autopilot": profile.label,
        # the rate loop the designs were made for
        "loop": {"rate_hz": loop.rate_hz, "out_max": loop.out_max, "autopilot": loop.autopilot},
        "ident": ident_rows,
        "axes": {ax: axis_summary(tu) for ax, tu in tunes.items()},
        "upload": upload,
        "robust": gate,
        "timings": {k: round(v, 2) for k, v in timings.items()},
    }
    if filters:
        summary["filters"] = filter_summary
    atomic_write_text(out / "autotune.json", jsontext.dumps(summary, indent=1) + "\n")
    write_report(summary, out)
    return summary


def design_filters(out: Path, profile: Profile, params: dict[str, float],
                   tunes: dict[str, AxisTune], models: dict[str, Any],
                   loop: OnboardLoop) -> tuple[dict[str, float], dict[str, Any]]:  # fmt: skip
    """The filters designed with the gains from the campaign's log
    (:func:`hexagcs.tune.autotune_filters.design_from_campaign`): ``tunes`` take the gains
    redesigned for them; returns the filter parameters and their summary."""
    from hexagcs.tune.autotune_filters import design_from_campaign

    jd, info = design_from_campaign(out / "campaign", profile, params, tunes, models, loop)
    for ax, a in jd.axes.items():
        tu = a["tune"]
        tu.source = tunes[ax].source
        tu.model, tu.fit = tunes[ax].model, tunes[ax].fit
        tu.notes = list(tu.notes) + [line for line in jd.lines if line.startswith(f"{ax}: ")]
        tunes[ax] = tu
    return dict(jd.params), {"design": jd.as_dict(), **info}


def measure_filters(verify_dir: Path, profile: Profile, params: dict[str, float],
                    tunes: dict[str, AxisTune]) -> dict[str, Any]:  # fmt: skip
    """What the filters did on the verification flight, or why that is not known."""
    from hexagcs.tune.autotune_filters import measure_verification

    try:
        return measure_verification(verify_dir, profile, params, tunes)
    except HexaError as exc:
        return {"error": str(exc)}


def _keep_interrupted(path: Path) -> None:
    """Move a directory an interrupted run left aside (``NAME.interruptedN``)."""
    if not path.exists():
        return
    n = 1
    while path.with_name(f"{path.name}.interrupted{n}").exists():
        n += 1
    path.rename(path.with_name(f"{path.name}.interrupted{n}"))


def axis_summary(tu: AxisTune) -> dict[str, Any]:
    """One axis of ``autotune.json``: the tune, its warnings with what to do, and the
    design against the flight (:func:`hexagcs.tune.advice.design_vs_flight`)."""
    d = tu.as_dict()
    d["warnings"] = [advise(w) for w in tu.warnings]
    d["identified_model"] = tu.model
    d["design_vs_flight"] = design_vs_flight(tu.designed, tu.verified, tu.predicted)
    return d
