"""The verification flights of new gains: each axis's rate step and doublet flown with
them, measured from the log, flown again where the log dropped the step's rise or its rate
was too noisy to read (hexagcs autotune and verify). What is measured, and how, is in
:mod:`hexagcs.tune.steps`; this is the flying.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from pathlib import Path
from typing import Any

from hexagcs.autopilots import Profile
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.tune.steps import (
    STEP_DEG_S,
    STEP_REFLIGHTS,
    STEP_S,
    VerificationError,
    doublet_from_dataset,
    louder_step,
    measure_step,
    step_hidden_by_log_gap,
    step_length_s,
    step_measured,
    verification_mission,
)


@contextlib.asynccontextmanager
async def vehicle_link(address: str | None, vehicle: Any = None):
    """A link to the vehicle: the ground station's own ``vehicle`` when it has one (the
    terminal UI's, whose ``udpin`` port a second connection could not bind; left open),
    else a short connection of its own to ``address``."""
    if vehicle is not None:
        yield vehicle
        return
    from hexagcs.vehicle import connect

    v = await connect(address, timeout=15.0)
    try:
        yield v
    finally:
        await v.close()


def require_flown(camp: Any, what: str) -> None:
    """Raise when the campaign ``camp`` was interrupted (a user's stop, a log left on the
    vehicle): the runner lands the vehicle and returns, and nothing measured may follow
    from a flight that did not happen."""
    if camp.status == "interrupted":
        from hexagcs.campaigns.runner import CampaignAborted

        raise CampaignAborted(
            f"{what} interrupted: {camp.manifest.get('reason', '')} (data so far in {camp.out_dir})"
        )


def _gap_warning(axis: str, step: dict[str, float], flights: int) -> str:
    gap = step["log_gap_s"]
    what = f"{gap * 1000:.0f} ms of records in" if math.isfinite(gap) else "the start of"
    return (
        f"{axis}: the log dropped {what} the rate step's rise in each of {flights} flights; "
        "its rise and overshoot are not what was flown (on a SITL run it slower; on a "
        "vehicle log fewer messages or raise LOG_FILE_BUFSIZE)"
    )


async def vehicle_profile(address: str, vehicle: Any = None) -> Profile:
    """The autopilot profile of the vehicle at ``address`` (one short connection), or of
    the connection ``vehicle``."""
    async with vehicle_link(address, vehicle) as v:
        return v.profile


async def verify(
    address: str,
    axes: list[str],
    out: Path,
    designs: dict[str, dict[str, list[float]]] | None = None,
    profile: Profile | None = None,
    flight: dict[str, float] | None = None,
    *,
    gyro_log: bool = False,
    vehicle: Any = None,
    progress=None,
    rates: dict[str, float] | None = None,
    smooth_hz: dict[str, float] | None = None,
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

    ``vehicle``: flown over that connection, already open (the runner's
    ``Options.vehicle``); ``progress``: the runner's progress of each flight. A flight
    interrupted (cancelled: the runner lands the vehicle) raises; nothing flies again.

    ``rates``: each axis's step (deg/s; default 20°/s); each step says what it flew
    (``step_deg_s``). ``smooth_hz``: each axis's cut-off for its rate's noise (about three
    times the designed loop's bandwidth): each step says the noise above it (``noise_pct``
    of the step) and, when the noise was over :data:`~hexagcs.tune.steps.SMOOTH_SHARE`
    of it and the step was read through that low-pass, ``smoothed_hz``. A step whose noise
    is over :data:`~hexagcs.tune.steps.NOISE_SHARE` of it is flown again, as large as
    :func:`~hexagcs.tune.steps.louder_step` says, in one more flight (``step-larger``), and
    measured there (``noise_pct_at_20dps``: the first step's noise).
    """
    designs = designs or {}
    rates = rates or {}
    smooth_hz = smooth_hz or {}
    if profile is None:
        profile = await vehicle_profile(address, vehicle)
    lengths = {
        ax: step_length_s(designs.get(ax), profile.verify_step_s.get(ax, STEP_S)) for ax in axes
    }
    mission = verification_mission(axes, profile, rates=rates, step_s=lengths)
    if gyro_log:
        mission = dataclasses.replace(mission, fast_gyro_log=True)
    opts = Options(address=address, vehicle=vehicle, progress=progress, fit_to_vehicle=False)
    camp = await run_campaign(mission, out, opts)
    require_flown(camp, "verification flight")
    flight_s = float(camp.sim_s)
    results = {}
    for ax in axes:
        path = out / "datasets" / f"{ax}_step_up.npz"
        results[ax] = (
            measure_step(path, designs.get(ax), rates.get(ax, STEP_DEG_S), smooth_hz.get(ax))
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
    for ax in axes:
        results[ax].setdefault("step_flights", 1)
    # A step whose rate is too noisy to read its peak is flown again, larger.
    louder = {ax: r for ax in axes if (r := louder_step(results[ax])) is not None}
    if louder:
        rates = {**rates, **louder}
        where = out / "step-larger"
        camp2 = await run_campaign(
            verification_mission(
                list(louder), profile, doublets=False, rates=rates, step_s=lengths
            ),
            where,
            opts,
        )
        require_flown(camp2, "verification flight")
        flight_s += float(camp2.sim_s)
        for ax in louder:
            path = where / "datasets" / f"{ax}_step_up.npz"
            step = (
                measure_step(path, designs.get(ax), rates[ax], smooth_hz.get(ax))
                if path.exists()
                else {}
            )
            r = results[ax]
            r["step_flights"] += 1
            if step_measured(step):
                first = r.get("noise_pct")
                r.update(step, step_dataset=str(path.relative_to(out)))
                r["noise_pct_at_20dps"] = first
    # Steps whose rise fell in a hole of the log, or that measured no rise at all, are
    # flown again (steps only), and the best-logged flight of each is kept.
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
        steps = verification_mission(again, profile, doublets=False, rates=rates, step_s=lengths)
        again_camp = await run_campaign(steps, where, opts)
        require_flown(again_camp, "verification flight")
        flight_s += float(again_camp.sim_s)
        for ax in again:
            path = where / "datasets" / f"{ax}_step_up.npz"
            step = (
                measure_step(path, designs.get(ax), rates.get(ax, STEP_DEG_S), smooth_hz.get(ax))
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
