"""ArduPilot's own AutoTune, flown by hexagcs on an ArduCopter, to compare against.

ArduCopter's AutoTune (flight mode 15, AUTOTUNE) twitches the vehicle axis by axis
(``AUTOTUNE_AXES``: 1 roll, 2 pitch, 4 yaw) and raises rate D and P until the bounce-back
reaches ``AUTOTUNE_AGGR``, then the angle P. Its documented procedure, which
:func:`run_ardupilot_autotune` follows:

1. take off and hover in an altitude-holding mode (ALT_HOLD, or LOITER when the vehicle
   has a position: AutoTune then holds it);
2. switch to AUTOTUNE with the sticks centred (any stick input, throttle included, pauses
   the tune: "pilot override");
3. wait until it says ``AutoTune: Success`` (``AutoTune: Failed`` ends it too);
4. land and disarm *in AUTOTUNE*: only a disarm in that mode saves the tuned gains
   ("AutoTune: Saved gains for …"); leaving the mode first puts the original gains back.

The flight goes through the campaign runner (:func:`hexagcs.campaigns.runner.run_campaign`
with a ``hover_task``): the same pre-flight checks, take-off, safety bounds, failsafe
settings and their restoring as an identification campaign, and no log download. The
result names the gains before and after, the flight's armed time and AutoTune's texts.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from hexagcs.autopilots.base import AXIS_CODES
from hexagcs.campaigns.mission import hover_mission
from hexagcs.campaigns.runner import Options, Runner, run_campaign
from hexagcs.errors import HexaError, NoVehicleError, RefusedError
from hexagcs.vehicle import read_params

AXIS_BITS = {"roll": 1, "pitch": 2, "yaw": 4}
MODE = "AUTOTUNE"
SUCCESS_TEXT = "AutoTune: Success"
FAILED_TEXT = "AutoTune: Failed"
#: Texts with which AutoTune gives up (its FAILED state) without saying "AutoTune: Failed":
#: a gain walked to its limit, or the twitch shrank to nothing. The vehicle then hovers in
#: AUTOTUNE with the original gains until the pilot leaves; on ArduPilot's SITL hexarotor
#: "Rate D Gain Determination Failed" came in about one roll tune in ten.
FAILED_TEXTS = (
    FAILED_TEXT,  # also "AutoTune: Failed to level, please tune manually"
    "AutoTune: Rate D Gain Determination Failed",
    "AutoTune: Rate P Gain Determination Failed",
    "AutoTune: Angle P Gain Determination Failed",
    "AutoTune: Twitch Size Determination Failed",
)
SAVED_TEXT = "AutoTune: Saved gains"
#: Vehicle seconds AutoTune may take for every axis before hexagcs gives up (it took
#: several minutes per axis on ArduPilot's SITL hexarotor).
MAX_TUNE_S = 1800.0
#: Vehicle seconds to come down with the throttle stick at the bottom, and to disarm.
LAND_S = 90.0
#: Height (m) and climb rate (m/s) below which the vehicle is taken to be on the ground.
GROUND_M = 0.3
STILL_MS = 0.15


def gain_names(profile: Any, axes: Iterable[str]) -> list[str]:
    """The rate-controller parameters of ``axes`` (P, I, D, FF, filters, IMAX) and the
    angle P and acceleration limits AutoTune also sets."""
    names: list[str] = []
    for ax in axes:
        names += list(profile.rate_gain_names(ax).names().values())
        code = AXIS_CODES[ax]
        names += [f"ATC_ANG_{code}_P", f"ATC_ACCEL_{code[0]}_MAX"]
    return names


def _mission(axes: Iterable[str], aggressiveness: float | None, altitude: float):
    mask = sum(AXIS_BITS[a] for a in axes)
    lines = [
        "[mission]",
        'name = "ardupilot_autotune"',
        'path = "onboard"',
        "rate_hz = 50",
        "angle_limit_deg = 30",
        "abort_angle_deg = 60",
        f"altitude_m = {altitude:g}",
        "settle_s = 2",
        "gap_s = 0",
        "max_drift_m = 100",
        "position_hold = true",
        "[mission.params]",
        f"AUTOTUNE_AXES = {mask}",
    ]
    if aggressiveness is not None:
        lines.append(f"AUTOTUNE_AGGR = {aggressiveness:g}")
    return hover_mission(lines, "ardupilot_autotune")


def autotune_ended(texts: list[str]) -> bool:
    """Whether AutoTune's texts say it is done: success, or one of the ways it fails."""
    return any(x.startswith((SUCCESS_TEXT, *FAILED_TEXTS)) for x in texts)


async def _fly_autotune(runner: Runner, record: dict[str, Any]) -> None:
    """The hover task: AUTOTUNE until it is done, then land and disarm in it."""
    v = runner.vehicle
    t = v.telemetry
    # AutoTune pauses on any stick away from the centre: no position loop on the sticks.
    runner.release_sticks()
    seq = t.text_seq
    texts: list[str] = record.setdefault("texts", [])
    try:
        await v.action.set_mode(MODE)
    except RefusedError as exc:
        raise RefusedError(f"the vehicle refused its AUTOTUNE mode: {exc}") from exc
    t_start = t.vehicle_time_s()
    read = [seq]

    def done() -> bool:
        if t.text_seq != read[0]:
            for x in t.texts_since(read[0]):
                if x.text.startswith("AutoTune"):
                    texts.append(x.text)
            read[0] = t.text_seq
        return autotune_ended(texts)

    runner.report("AutoTune")
    await runner.watch(done, MAX_TUNE_S, "AutoTune")
    record["tune_s"] = round(t.vehicle_time_s() - t_start, 2)
    record["success"] = any(x.startswith(SUCCESS_TEXT) for x in texts)
    if not record["success"]:
        return  # the runner lands it (LAND): the original gains stay
    # Down in AUTOTUNE with the throttle stick at the bottom, then disarm there: saved.
    runner.report("landing in AUTOTUNE")
    v.manual.sticks.set(roll=0.0, pitch=0.0, yaw=0.0, throttle=0.0)
    await runner.watch(
        lambda: not t.armed or (t.altitude < GROUND_M and abs(t.climb) < STILL_MS),
        LAND_S,
        "landing in AUTOTUNE",
    )
    end = time.monotonic() + runner.wall_timeout(LAND_S)
    while t.armed:
        # ArduCopter refuses to disarm until its land detector says it is down.
        with contextlib.suppress(HexaError):
            await v.action.disarm()
        if t.armed:
            if time.monotonic() > end:
                raise NoVehicleError("AutoTune: the vehicle would not disarm after landing")
            await t.sleep(1.0)
    # The save is reported right after the disarm.
    with contextlib.suppress(TimeoutError):
        await t.wait_for(lambda tt: any(x.startswith(SAVED_TEXT) for x in texts) or done(), 3.0)
    done()


async def run_ardupilot_autotune(
    address: str,
    out: Path,
    axes: Iterable[str] = ("roll", "pitch", "yaw"),
    aggressiveness: float | None = None,
    altitude: float = 10.0,
    progress=None,
) -> dict[str, Any]:
    """Fly ArduCopter's AutoTune on ``axes`` and return what it did.

    Parameters
    ----------
    address : str
        The vehicle (an ArduCopter: its profile must be the ``arducopter`` one).
    out : Path
        Directory of the flight's campaign record (``manifest.json``, tlog).
    axes : iterable of str
        AUTOTUNE_AXES as names.
    aggressiveness : float, optional
        AUTOTUNE_AGGR (the vehicle's value when None).
    altitude : float
        Hover height (m) the tune is flown at.

    Returns
    -------
    dict
        ``before`` and ``after`` (the gains read from the vehicle), ``flight_s`` (armed
        vehicle seconds), ``tune_s`` (seconds in AUTOTUNE until it was done),
        ``success``, ``texts`` (its STATUSTEXTs), ``wall_s``.

    Raises
    ------
    RefusedError
        When the vehicle is not an ArduCopter, or refuses AUTOTUNE.
    HexaError
        When AutoTune fails or the flight aborts (the original gains stay).
    """
    from hexagcs.tune.autotune import vehicle_profile

    axes = list(axes)
    profile = await vehicle_profile(address)
    if not profile.has_autotune_mode:
        raise RefusedError(f"{profile.name} has no ArduPilot AutoTune mode")
    names = gain_names(profile, axes)
    wall0 = time.monotonic()
    before = await read_params(address, names)
    record: dict[str, Any] = {}

    async def task(runner: Runner) -> None:
        await _fly_autotune(runner, record)

    camp = await run_campaign(
        _mission(axes, aggressiveness, altitude),
        out,
        Options(address=address, progress=progress, hover_task=task, download_log=False),
    )
    if not record.get("success"):
        said = "; ".join(record.get("texts", [])[-3:]) or "no AutoTune text"
        raise HexaError(f"ArduPilot's AutoTune did not succeed ({said}); the gains stay")
    after = await read_params(address, names)
    return {
        "axes": axes,
        "before": before,
        "after": after,
        "flight_s": float(camp.sim_s),
        "tune_s": record.get("tune_s", math.nan),
        "success": True,
        "saved": any(x.startswith(SAVED_TEXT) for x in record.get("texts", [])),
        "texts": record.get("texts", []),
        "wall_s": round(time.monotonic() - wall0, 2),
    }
