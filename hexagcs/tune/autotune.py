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
from collections.abc import Awaitable, Callable, Mapping
from pathlib import Path
from typing import Any

from hexagcs import jsontext, paramfile, uploads
from hexagcs.autopilots import Profile, manifest_profile
from hexagcs.campaigns.hold import changed_since, holding
from hexagcs.campaigns.mission import Mission
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.errors import HexaError, NotVerifiedError, RefusedError, VehicleBusyError
from hexagcs.tune.advice import advise, design_vs_flight
from hexagcs.tune.angle_stage import angle_stage, stage_params, stage_summary, verify_angles
from hexagcs.tune.autotune_report import write_report
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.pipeline import (  # noqa: F401  (the pipeline's names, as autotune's)
    DEFAULT_M,
    DESIGNED_OS_MAX,
    MIN_FIT_PCT,
    PM_WANTED,
    AxisTune,
    campaign_loop,
    ident_and_tune,
    step_summary,
    tune_axis,
    tune_dataset_axis,
    tune_from_models,
)
from hexagcs.tune.steps import (  # noqa: F401  (the verification's names, as autotune's)
    DOUBLET_PULSE_S,
    STEP_DEG_S,
    STEP_GAP_SHARE,
    STEP_REFLIGHTS,
    STEP_S,
    VerificationError,
    doublet_from_dataset,
    louder_step,
    measure_step,
    predicted_step,
    smoothing_hz,
    step_from_dataset,
    step_from_record,
    step_hidden_by_log_gap,
    step_length_s,
    step_measured,
    step_samples,
    verification_head,
    verification_mission,
    verification_rates,
)
from hexagcs.tune.verify_flights import (  # noqa: F401  (the verification's, as autotune's)
    require_flown,
    vehicle_link,
    vehicle_profile,
    verify,
)
from hexagcs.uploads import refuse_partial_upload
from hexagcs.workers import PRELOAD, cpu_pool
from sitl.fileio import atomic_write_text


def _pause(sitl, stop: bool) -> None:
    """Freeze (SIGSTOP) or resume (SIGCONT) a local vehicle process; POSIX only."""
    proc = getattr(sitl, "proc", None)
    if proc is None or proc.poll() is not None or not hasattr(signal, "SIGSTOP"):
        return
    with contextlib.suppress(OSError):
        os.kill(proc.pid, signal.SIGSTOP if stop else signal.SIGCONT)


def _stage(on_stage, stage: str, detail: str = "") -> None:
    """Tell ``on_stage`` (when given) which part of the loop runs now; it may raise a
    :class:`~hexagcs.errors.HexaError` to stop the loop there (a user's stop)."""
    if on_stage is not None:
        on_stage(stage, detail)


async def _upload(
    address: str,
    params: dict[str, float],
    out: Path,
    keep_previous: bool = False,
    vehicle: Any = None,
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
    ``vehicle``: over that connection (:func:`vehicle_link`).
    """

    first = dict(first or {})
    async with vehicle_link(address, vehicle) as v:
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
    address: str,
    manifest: dict[str, Any],
    expected: dict[str, float],
    before: str,
    vehicle: Any = None,
) -> None:
    """Refuse (exit 8) when the vehicle is no longer as the campaign left it
    (:func:`hexagcs.campaigns.hold.changed_since`): another ground station flew or retuned it."""
    async with vehicle_link(address, vehicle) as v:
        why = await changed_since(v, manifest, expected)
    if why:
        raise VehicleBusyError(
            f"before {before}: the vehicle is not as the campaign left it ({why}); another "
            "ground station had it: nothing was changed, run the autotune again"
        )


async def _restore(address: str, params: dict[str, float], vehicle: Any = None) -> bool:
    try:
        async with vehicle_link(address, vehicle) as v:
            return (await v.param.upload(params)).ok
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
    vehicle: Any = None,
    progress=None,
    on_stage=None,
    also: Callable[[], Awaitable[Any]] | None = None,
    gyro_log: bool = False,
    rates: dict[str, float] | None = None,
    smooth_hz: dict[str, float] | None = None,
) -> tuple[dict[str, Any], dict[str, dict[str, float]]]:
    """Upload ``gains`` (:func:`_upload`) and :func:`verify` ``axes`` with them; the
    upload's report and the verification. A verification that fails (a safety abort, a
    lost link, a step that measured nothing) puts the previous gains back before the
    error is raised. ``also``: flights that verify more after the rate steps (the angle
    steps of :mod:`hexagcs.tune.angle_stage`), under the same rule. ``rates``,
    ``smooth_hz``: each axis's step and its cut-off for a noisy rate (:func:`verify`).

    With the campaign's ``manifest``, the vehicle must still be as the campaign left it
    (``flown_params``: the gains it flew with) before the upload, and carry ``gains``
    before the verification (:func:`_check_as_left`). ``resume``: an interrupted run's
    ``previous.param`` holds the gains from before any upload and is kept, and its
    verification is moved aside.

    ``vehicle``: over that connection, already open (:func:`vehicle_link`); ``progress``
    follows the verification flights (the runner's); ``on_stage`` hears ``"upload"`` and
    ``"verification"`` begin (:func:`_stage`). A verification cancelled (its task) puts
    the previous gains back too, and the cancellation goes on.
    """
    _stage(on_stage, "upload", f"{len(gains)} gains")
    if manifest is not None:
        await _check_as_left(
            address, manifest, flown_params or {}, "uploading gains", vehicle=vehicle
        )
    first = None
    if gyro_log and profile is not None:
        from hexagcs.tune.autotune_filters import enabling

        first = await enabling(address, profile, gains)
    upload, before = (
        await _upload(address, gains, out, keep_previous=resume, vehicle=vehicle, first=first)
        if gains
        else ({"ok": True}, {})
    )
    if gyro_log and profile is not None and gains:
        from hexagcs.tune.autotune_filters import reboot_if_needed

        upload["reboot"] = await reboot_if_needed(address, profile, before, gains)
    if resume:
        _keep_interrupted(out / "verify")
        _keep_interrupted(out / "verify-angle")
    if manifest is not None:
        await _check_as_left(address, manifest, gains, "verifying", vehicle=vehicle)
    try:
        _stage(on_stage, "verification", ", ".join(axes))
        verified = (
            await verify(
                address,
                axes,
                out / "verify",
                designs,
                profile,
                flown,
                gyro_log=gyro_log,
                vehicle=vehicle,
                progress=progress,
                rates=rates,
                smooth_hz=smooth_hz,
            )
            if axes
            else {}
        )
        if also is not None:
            await also()
    except asyncio.CancelledError:
        await _restore(address, before, vehicle)
        raise
    except HexaError as exc:
        # The new gains did not fly: put the old ones back before anyone flies again.
        restored = await _restore(address, before, vehicle)
        if restored and gains:
            uploads.finish(out, "restored")
        raise NotVerifiedError(
            f"verification failed with the new gains ({exc}); "
            + (
                "the previous gains are back on the vehicle"
                if restored
                else f"restoring the previous gains failed: upload {out / 'previous.param'}"
            )
        ) from exc
    return upload, verified


def robust_check(
    tunes: dict[str, AxisTune],
    models: dict[str, Any],
    params: dict[str, float],
    loop: OnboardLoop,
    samples: int,
    profile: Profile | None = None,
    excited_from_hz: Mapping[str, float] | None = None,
) -> dict[str, Any] | None:
    """The robust gate before upload (:func:`hexagcs.robust.gate.robust_gate`): designs that
    fail on the drawn vehicles are replaced by the fallback design of the axis that flies
    best on them (any identified model, any pole pair that passes the checks), or dropped.
    With ``profile`` every design is flown with the angle P the angle stage designs on it
    (:func:`hexagcs.tune.angle_stage.design_axis`), as it will be uploaded.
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

    bound = {
        ax: (tu.source.how.get("overshoot_max") if tu.source is not None else None)
        for ax, tu in tunes.items()
    }

    setpoint = {ax: tu.source.how.get("setpoint") if tu.source is not None else None
                for ax, tu in tunes.items()}  # fmt: skip

    def confirm(tu: AxisTune):
        return checked_fallback(tu, loop, bound.get(tu.axis) or math.inf, setpoint.get(tu.axis))

    outer = None
    if profile is not None:
        from hexagcs.tune.angle_stage import continuous_of, design_axis

        def outer(tu: AxisTune) -> dict[str, float]:
            chosen = continuous_of(models.get(tu.axis))
            a = design_axis(
                tu,
                profile,
                {**params, **tu.params},
                identified=chosen,
                excited_from_hz=(excited_from_hz or {}).get(tu.axis),
            )
            return a.params if a is not None else {}

    record = robust_gate(
        tunes, base, candidates, samples=samples, jobs=1, confirm=confirm, loop_model=model,
        outer=outer,
    )  # fmt: skip
    return record.as_dict()


async def autotune(
    mission: Mission,
    out: Path,
    address: str | None = None,
    progress=None,
    robust_samples: int | None = None,
    resume: bool = False,
    vehicle: Any = None,
    on_stage=None,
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

    ``vehicle``: a ground station's own connection, already open (the terminal UI's),
    that every flight, read and upload goes over instead of connections to ``address``
    (then only named in messages); it is left open, and the ground station holds the
    vehicle meanwhile. ``progress`` follows the flights (the runner's
    :class:`~hexagcs.campaigns.runner.Progress`, the verification's too); ``on_stage``
    is called with ``(stage, detail)`` as the loop enters ``"campaign"``,
    ``"identification"``, ``"design"``, ``"upload"`` and ``"verification"`` (a
    :class:`~hexagcs.errors.HexaError` it raises stops the loop there; from the
    verification on, the previous gains are put back).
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
    if vehicle is not None:
        from hexagcs.uploads import partial_upload

        why = await partial_upload(vehicle, address or "the ground station's connection")
        if why:
            from hexagcs.errors import PartialUploadError

            raise PartialUploadError(why)
    elif address is None:
        sitl = LocalSitl(speedup="max", state_dir=out / "vehicle", seed=mission.seed)
        sitl.start()
        address = await sitl.wait_ready()
    else:
        # Gains before autotune are only the vehicle's own when no upload was left
        # half-done on it.
        await refuse_partial_upload(address)
    try:
        _stage(on_stage, "campaign", mission.name)
        camp = await run_campaign(
            mission,
            out / "campaign",
            Options(
                address=address,
                progress=progress,
                sim_truth=sitl is not None,
                resume=resume,
                vehicle=vehicle,
            ),
        )
        require_flown(camp, "campaign")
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
        if sitl is None and vehicle is None:
            await hold.enter_async_context(holding(address))
        _stage(on_stage, "identification", f"{len(camp.datasets)} datasets")
        data, truths = await asyncio.to_thread(read_campaign, out / "campaign")
        # A local vehicle at --speedup max simulates flat out even on the ground, taking a
        # core that identification needs; it is frozen until the gains go up.
        _pause(sitl, True)
        tunes: dict[str, AxisTune] = {}
        used_models: dict[str, Any] = {}
        ident_rows = {}
        loop = campaign_loop(profile, params, data)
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
                _stage(
                    on_stage,
                    "identification",
                    f"{ax}: {used.name}, " + ("gains designed" if tu.params else "no design"),
                )
                used_models[ax] = used
                save_model(out / "models" / f"{ax}.json", used)
                ident_rows[ax] = row
                tunes[ax] = tu
        timings["ident_tune_s"] = time.monotonic() - t1
        t_gate = time.monotonic()
        _stage(on_stage, "design", f"robust check on {robust_samples} drawn vehicles")
        gate = await asyncio.to_thread(
            robust_check,
            tunes,
            used_models,
            params,
            loop,
            robust_samples,
            profile,
            mission.lowest_excited(),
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
        # The outer loop on the closed rate loops just designed, uploaded with them.
        t_angle = time.monotonic()
        angles = await asyncio.to_thread(
            angle_stage, tunes, profile, {**params, **gains}, used_models, mission.lowest_excited()
        )
        timings["angle_design_s"] = time.monotonic() - t_angle
        gains.update(stage_params(angles))
        comments = [f"hexagcs autotune of {mission.name}"]
        for tu in tunes.values():
            if tu.lam is not None:
                comments.append(
                    f"{tu.axis}: lambda = {tu.lam.real:.3g}{tu.lam.imag:+.3g}j, KP {tu.kp:.4g} "
                    f"KI {tu.ki:.4g} KD {tu.kd:.4g}, PM {tu.margins['flown_pm_deg']:.0f} deg"
                )
        for a in angles.values():
            if a.design is not None:
                comments.append(
                    f"{a.axis}: angle P {a.design.p:.3g} 1/s, predicted overshoot "
                    f"{a.design.step.overshoot_pct:.1f} %, PM {a.design.margins.pm_deg:.0f} deg"
                )
        paramfile.save(out / "gains.param", gains, comments=tuple(comments))
        flown_params = {n: params[n] for n in gains if n in params}
        rates = verification_rates(tunes)
        for ax, tu in tunes.items():
            if tu.params:
                tu.predicted = predicted_step(
                    tu, profile, {**params, **gains}, rates.get(ax, STEP_DEG_S)
                )
        t2 = time.monotonic()
        axes = [ax for ax, tu in tunes.items() if tu.params]
        designs = {ax: tunes[ax].closed_loop for ax in axes}
        smooth_hz = {ax: f for ax in axes if (f := smoothing_hz(tunes[ax])) is not None}
        flown: dict[str, float] = {}

        async def fly_angles() -> None:
            t_a = time.monotonic()
            await verify_angles(address, angles, out / "verify-angle", profile, vehicle, progress)
            timings["angle_verify_s"] = time.monotonic() - t_a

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
            vehicle=vehicle,
            progress=progress,
            on_stage=on_stage,
            also=fly_angles if angles else None,
            gyro_log=filters,
            rates={ax: r for ax, r in rates.items() if ax in axes},
            smooth_hz=smooth_hz,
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
            if m.get("smoothed_hz") or m.get("step_deg_s", STEP_DEG_S) != rates.get(ax, STEP_DEG_S):
                # predicted for the step flown, read as it was (through the same low-pass)
                tunes[ax].predicted = predicted_step(
                    tunes[ax],
                    profile,
                    {**params, **gains},
                    m.get("step_deg_s", STEP_DEG_S),
                    m.get("smoothed_hz"),
                )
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
        # the outer loop: each axis's angle P, its checks and its angle step
        "angle": stage_summary(angles),
        "upload": upload,
        "robust": gate,
        # the campaign's own (a virtual control at its limit, a log that dropped records)
        "campaign_warnings": list(camp.manifest.get("warnings", [])),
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
