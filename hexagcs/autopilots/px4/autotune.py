"""PX4's own autotune (``mc_autotune_attitude_control``), flown by hexagcs to compare against.

PX4's multicopter autotune injects steps of ``MC_AT_SYSID_AMP`` into the rate loop axis by
axis while the vehicle hovers, fits a model, and computes rate and attitude gains for
``MC_AT_RISE_TIME``. Its documented procedure, which :func:`run_px4_autotune` follows:

1. take off and hover in a mode that holds the vehicle (POSCTL here; Hold and ALTCTL do
   too), the sticks centred (a roll or pitch stick beyond 5 % aborts it);
2. send MAV_CMD_DO_AUTOTUNE_ENABLE (param1 1) and send it again to poll: COMMAND_ACK
   IN_PROGRESS with ``progress`` 0 init, 20 roll, 40 pitch, 60 yaw, 80 verification, 95
   waiting for the disarm; FAILED when it gave up (after 20 s in any one state);
3. land and disarm: with ``MC_AT_APPLY`` 1 (its default) the gains are written then.

The flight goes through the campaign runner (:func:`hexagcs.campaigns.runner.run_campaign`
with a ``hover_task``): the same pre-flight checks, take-off, safety bounds, failsafe
settings and their restoring as an identification campaign, and no log download.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from hexagcs.campaigns.mission import hover_mission
from hexagcs.campaigns.runner import Options, Runner, run_campaign
from hexagcs.errors import HexaError, NoVehicleError, RefusedError
from hexagcs.link.mav import M
from hexagcs.vehicle import read_params

#: ``progress`` of its answer once it identified every axis and waits for the disarm.
WAITING_FOR_DISARM = 95
#: Vehicle seconds it may take before hexagcs gives up (five states of at most 20 s each).
MAX_TUNE_S = 150.0
#: Vehicle seconds between two polls.
POLL_S = 1.0
#: Wall seconds an answer to a poll may take.
ANSWER_S = 2.0


def gain_names(profile: Any) -> list[str]:
    """The rate-controller parameters of every axis and the attitude P gains it sets."""
    names: list[str] = []
    for ax in ("roll", "pitch", "yaw"):
        rate = profile.rate_gain_names(ax)
        names += [*rate.names().values(), f"MC_{ax.upper()}_P"]
    return names


def _mission(altitude: float):
    lines = [
        "[mission]",
        'name = "px4_autotune"',
        'path = "pilot"',
        "rate_hz = 50",
        "angle_limit_deg = 30",
        "abort_angle_deg = 60",
        f"altitude_m = {altitude:g}",
        "settle_s = 2",
        "gap_s = 0",
        "max_drift_m = 100",
        "position_hold = false",
    ]
    return hover_mission(lines, "px4_autotune")


async def poll(vehicle: Any) -> tuple[int, int] | None:
    """Send MAV_CMD_DO_AUTOTUNE_ENABLE once; its answer (result, progress), or None."""
    tm = vehicle.telemetry
    conn = vehicle.action.conn
    command = M.MAV_CMD_DO_AUTOTUNE_ENABLE
    conn.send(
        M.MAVLink_command_long_message(
            tm.target_system, tm.target_component, command, 0, 1, 0, 0, 0, 0, 0, 0
        )
    )

    def is_ack(m) -> bool:
        return m.command == command and m.get_srcSystem() == tm.target_system

    ack = await conn.wait_message(is_ack, ANSWER_S, types=("COMMAND_ACK",))
    return None if ack is None else (int(ack.result), int(ack.progress))


async def _fly(runner: Runner, record: dict[str, Any]) -> None:
    """The hover task: start the tune, poll it until it waits for the disarm."""
    v = runner.vehicle
    t = v.telemetry
    runner.release_sticks()  # centred: a stick beyond 5 % aborts it
    progress: list[tuple[float, int, int]] = record.setdefault("progress", [])
    t0 = t.vehicle_time_s()
    runner.report("PX4 autotune")
    while True:
        answer = await poll(v)
        now = t.vehicle_time_s() - t0
        if answer is not None:
            result, p = answer
            if not progress or progress[-1][1:] != (result, p):
                progress.append((round(now, 2), result, p))
            if result in (M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED):
                raise RefusedError(f"PX4 refused its autotune (result {result})")
            if result == M.MAV_RESULT_FAILED:
                record["success"] = False
                return  # the runner lands it: the gains stay
            if p >= WAITING_FOR_DISARM or result == M.MAV_RESULT_ACCEPTED:
                break
        if now > MAX_TUNE_S:
            raise NoVehicleError(f"PX4's autotune not done after {MAX_TUNE_S:g} s")
        await runner.watch(_after(t, POLL_S), POLL_S, "PX4 autotune")
    record["tune_s"] = round(t.vehicle_time_s() - t0, 2)
    record["success"] = True  # the runner lands it in AUTO.LAND; the disarm applies them


def _after(t: Any, seconds: float):
    """A condition that holds ``seconds`` of vehicle time from now."""
    end = t.vehicle_time_s() + seconds
    return lambda: t.vehicle_time_s() >= end


async def run_px4_autotune(
    address: str, out: Path, altitude: float = 4.0, progress=None
) -> dict[str, Any]:
    """Fly PX4's autotune and return what it did: ``before`` and ``after`` (the gains read
    from the vehicle), ``flight_s`` (armed vehicle seconds), ``tune_s`` (from its start
    until it waited for the disarm), ``progress`` (vehicle s, result, progress), ``wall_s``.

    Raises
    ------
    RefusedError
        When the vehicle is not a PX4, or refuses the command.
    HexaError
        When the tune fails or the flight aborts (the original gains stay).
    """
    from hexagcs.tune.autotune import vehicle_profile

    profile = await vehicle_profile(address)
    if profile.key != "px4":
        raise RefusedError(f"{profile.name} has no PX4 autotune")
    names = gain_names(profile)
    wall0 = time.monotonic()
    before = await read_params(address, names)
    record: dict[str, Any] = {}

    async def task(runner: Runner) -> None:
        await _fly(runner, record)

    camp = await run_campaign(
        _mission(altitude),
        out,
        Options(address=address, progress=progress, hover_task=task, download_log=False),
    )
    if not record.get("success"):
        said = ", ".join(f"{p}% ({r})" for _, r, p in record.get("progress", [])[-3:])
        raise HexaError(f"PX4's autotune did not succeed (last answers: {said}); the gains stay")
    after = await read_params(address, names)
    return {
        "before": before,
        "after": after,
        "flight_s": float(camp.sim_s),
        "tune_s": record.get("tune_s", math.nan),
        "progress": record.get("progress", []),
        "applied": after != before,
        "wall_s": round(time.monotonic() - wall0, 2),
    }
