"""``hexagcs autotune --filters``: the gyro filters designed with the gains from the
identification flight, and what they did measured on the verification flight.

* :func:`design_from_campaign`: the campaign's log (fast gyro logged for it, see
  ``Mission.fast_gyro_log``) through ``hexagcs filters``' analysis with the vehicle's filter
  model, then :func:`hexagcs.filters.joint.design` on each axis's model and design: the
  axes' tunes redesigned for the chosen filters and the filter parameters to upload.
* :func:`measure_verification`: the verification flight's log: each motor peak's level
  post- against pre-filter (the attenuation flown), the post-filter spectrum predicted
  from the pre-filter gyro with the filters on the vehicle against the logged one, and the
  D-term noise in hover, clear of the flight's manoeuvres (logged PIDR/PIDP/PIDY.D where
  the log has them; the D term of the
  logged post-filter gyro, and of the pre-filter gyro through the flown filters beside it).

See docs/filters.md, "Filters and gains from one flight".
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hexagcs.errors import HexaError
from hexagcs.filters import analysis, joint, report, spectra
from hexagcs.filters.dterm.noise import dterm_noise, dterm_rms
from hexagcs.filters.joint.study import clear_of, hover_post

#: How long a rebooted vehicle may take to answer again (wall seconds).
REBOOT_TIMEOUT_S = 60.0


async def enabling(address: str, profile: Any, params: Mapping[str, float]) -> dict[str, float]:
    """The filter parameters to set before the others (:meth:`FilterModel.enabling_params`)."""
    from hexagcs.vehicle import connect

    model = profile.filter_model()
    wanted = [n for n in params if n.endswith("ENABLE")]
    if not wanted:
        return {}
    v = await connect(address, timeout=15.0)
    try:
        current = {n: await v.param.get(n) for n in wanted}
    finally:
        await v.close()
    return model.enabling_params(params, current)


async def reboot_if_needed(address: str, profile: Any, before: Mapping[str, float],
                           params: Mapping[str, float]) -> dict[str, Any]:  # fmt: skip
    """Reboot the vehicle (on the ground, disarmed) when a filter parameter uploaded takes
    effect only then (:meth:`FilterModel.reboot_params`), wait for it and read the uploaded
    values back. Returns what was done; HexaError when it does not come back as uploaded."""
    from hexagcs.vehicle import connect

    names = profile.filter_model().reboot_params(before, params)
    if not names:
        return {"needed": False}
    v = await connect(address, timeout=15.0)
    try:
        if v.telemetry.armed:
            raise HexaError(f"{', '.join(names)} need a reboot, and the vehicle is armed")
        await v.reboot(REBOOT_TIMEOUT_S)
        back = {n: await v.param.get(n) for n in params}
    finally:
        await v.close()
    wrong = [n for n, x in params.items() if not np.isclose(back[n], x, rtol=1e-5, atol=1e-6)]
    if wrong:
        raise HexaError(f"after the reboot the vehicle holds other values of {', '.join(wrong)}")
    return {"needed": True, "why": names}


def flight_logs(directory: Path) -> list[Path]:
    """The onboard logs a campaign directory holds (``flightN.bin``/``.ulg``), in order."""
    return sorted(p for p in Path(directory).glob("flight*.*") if p.suffix in (".bin", ".ulg"))


def analysed(directory: Path, profile: Any, axis: str = "roll") -> tuple[Path, dict, dict]:
    """The first of a campaign's logs with gyro data to analyse, analysed with the vehicle's
    filter model: (log, report, work). HexaError when none has."""
    why = []
    for log in flight_logs(directory):
        try:
            rep, work = report.analyse(log, axis=axis, model=profile.filter_model())
        except HexaError as exc:
            why.append(str(exc))
            continue
        return log, rep, work
    raise HexaError(
        f"{directory}: no flight log with fast gyro data ({'; '.join(why) or 'no log'}): "
        "the filters cannot be designed"
    )


def design_from_campaign(campaign: Path, profile: Any, params: Mapping[str, float],
                         tunes: Mapping[str, Any], models: Mapping[str, Any],
                         loop: Any) -> tuple[joint.JointDesign, dict[str, Any]]:  # fmt: skip
    """Filters and gains together from the identification campaign (module docstring).

    Returns the design (its ``axes[ax]["tune"]`` replace ``tunes``) and the analysis of the
    log it was made from (``log``, ``warnings``, ``source``)."""
    log, rep, work = analysed(campaign, profile)
    noise = joint.NoiseStudy.from_analysis(work, manoeuvre_windows(campaign, log.name))
    axes = {}
    for ax, tu in tunes.items():
        if tu.params and ax in models:
            kd, ctl = current_gains(profile, params, ax, loop)
            how = dict(tu.source.how) if tu.source else {}
            axes[ax] = joint.AxisInput(models[ax], tu, how, kd, ctl)
    jd = joint.design(noise, axes, loop, params)
    info = {"log": log.name, "source": rep["source"], "warnings": rep["warnings"],
            "spectra_of": rep["spectra_of"]}  # fmt: skip
    return jd, info


def current_gains(profile: Any, params: Mapping[str, float], axis: str,
                  loop: Any) -> tuple[float | None, Any]:  # fmt: skip
    """The vehicle's current KD on ``axis`` and the controller its current gains fly (the
    loop model's; None for either where it does not read them back)."""
    from hexagcs.errors import UnsupportedError

    lm = profile.loop_model()
    try:
        kp, ki, kd = lm.flown_pid(params, axis)
    except UnsupportedError:
        return None, None
    try:
        return kd, lm.flown_controller(params, axis)
    except UnsupportedError:
        pass
    try:
        return kd, lm.loop_controller(kp, ki, kd, loop)
    except UnsupportedError:
        return kd, None


def logged_dterm(log: Path, axes: list[str], rate_hz: float,
                 windows: list[tuple[float, float]]) -> dict[str, float | None]:  # fmt: skip
    """RMS of the logged D terms (PIDR/PIDP/PIDY.D) within the hover's ``windows`` (s) above
    the noise band (:func:`hexagcs.filters.dterm.noise.dterm_rms`), per axis; None where the log
    has none."""
    from hexagcs.logfiles import dataflash

    names = {"roll": "PIDR", "pitch": "PIDP", "yaw": "PIDY"}
    out: dict[str, float | None] = {ax: None for ax in axes}
    if log.suffix != ".bin":
        return out
    try:
        data = dataflash.read(log, types=tuple(names[a] for a in axes))
    except HexaError:
        return out
    for ax in axes:
        rec = data.messages.get(names[ax])
        if rec is None or "D" not in rec or "TimeUS" not in rec:
            continue
        t = np.asarray(rec["TimeUS"], dtype=float) / 1e6
        d = np.asarray(rec["D"], dtype=float)
        parts = [d[(t >= a) & (t <= b)] for a, b in windows]
        out[ax] = dterm_rms([x for x in parts if x.size], rate_hz)
    return out


def manoeuvre_windows(campaign: Path, log_name: str) -> list[tuple[float, float]]:
    """The (start, end) vehicle times (s) of the manoeuvres a campaign flew in the flight
    whose log is ``log_name`` (its ``manifest.json``'s windows); none when not recorded."""
    import json

    try:
        man = json.loads((Path(campaign) / "manifest.json").read_text())
    except (OSError, ValueError):
        return []
    return [
        (w["start_us"] * 1e-6, w["end_us"] * 1e-6)
        for f in man.get("flights", [])
        if f.get("log") == log_name
        for w in f.get("windows", [])
        if "start_us" in w and "end_us" in w
    ]


def measure_verification(verify_dir: Path, profile: Any, params: Mapping[str, float],
                         tunes: Mapping[str, Any]) -> dict[str, Any]:  # fmt: skip
    """What the filters did on the verification flight (module docstring)."""
    log, rep, work = analysed(verify_dir, profile)
    g, hover = work["g"], work["hover"]
    pre_spec = work["hover_spec"] if work["measured_pre"] else None
    post = hover_post(g, hover)
    peaks = []
    if pre_spec is not None and post:
        post_spec = spectra.welch(post)
        for p in work["hover_peaks"]:
            peaks.append({"f_hz": p.f_hz, "pre_db": pre_spec.level_db(p.f_hz),
                          "post_db": post_spec.level_db(p.f_hz),
                          "attenuation_db": pre_spec.level_db(p.f_hz) - post_spec.level_db(p.f_hz)})  # fmt: skip
        # which are motor harmonics: those of the throttle bins' classification
        kinds = {}
        for b in work["study"].bins:
            for q in b.peaks:
                kinds.setdefault(round(q.f_hz), q.kind)
        for r in peaks:
            r["kind"] = next((k for f, k in kinds.items() if abs(f - r["f_hz"]) <= 3), "unknown")
    pred = rep.get("prediction") or {}
    fs = float(np.median([b.fs for b in g.batches]))
    flown_noise, from_pre = {}, {}
    # the D term's noise in hover: batches clear of the flight's steps and doublets, whose
    # own motion above 20 Hz (a step's edge) would be counted as noise
    flown = manoeuvre_windows(verify_dir, log.name)
    post = clear_of(post, flown)
    filtered = [b.xyz for b in post]
    pre_hover = clear_of(list(work["hover_batches"]), flown) if work["measured_pre"] else []
    for ax, tu in tunes.items():
        if not tu.params:
            continue
        fset = g.model.from_params({**g.params, **params}, work["current"].gyro_rate_hz, ax)
        fset = fset.with_rates(fs)
        flown_noise[ax] = dterm_noise(filtered, fs, fset, tu.kd, ax)
        # the same D term from the pre-filter gyro through the flown filters: a cross-check
        # of the one above (the batch sampler writes the post-filter samples as integers,
        # and its pre- and post-filter batches are of different moments)
        refiltered = [b.xyz for b in analysis.refilter(g, fset, pre_hover)]
        from_pre[ax] = dterm_noise(refiltered, fs, fset, tu.kd, ax)
    windows = [(b.t0, b.t1) for b in post]
    logged = logged_dterm(log, list(flown_noise), work["current"].loop_rate_hz, windows)
    return {
        "log": log.name, "source": rep["source"], "warnings": rep["warnings"],
        "peaks": peaks, "prediction_check": pred.get("check", []),
        "dterm_noise": {ax: {"from_post_filter_gyro": flown_noise[ax],
                             "from_pre_filter_gyro": from_pre[ax], "logged": logged.get(ax),
                             "batches": {"post_filter": len(post), "pre_filter": len(pre_hover)}}
                        for ax in flown_noise},
    }  # fmt: skip
