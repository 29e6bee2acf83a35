"""A mission against the limits of the vehicle that will fly it.

:func:`vehicle_problems` takes a validated mission, the vehicle's autopilot profile and
its parameters, and lists what that vehicle cannot fly: manoeuvres its System ID mode
cannot take (axis, signal, noise, SID_T_REC), angles beyond its lean limit, stick
references beyond full stick, dataset rates above its loop rate, and mission parameters
it does not have. Pure: the runner and ``hexagcs campaign check --connect`` call it.
"""

from __future__ import annotations

from collections.abc import Mapping

from hexagcs.autopilots.base import Profile
from hexagcs.campaigns.mission import Mission


def vehicle_problems(
    mission: Mission, profile: Profile, params: Mapping[str, float], path: str | None = None
) -> list[str]:
    """Why ``mission`` cannot be flown by this vehicle (empty when it can).

    Parameters
    ----------
    mission : Mission
    profile : Profile
        The connected vehicle's autopilot.
    params : Mapping[str, float]
        Its parameters (all of them, as fetched).
    path : str, optional
        Overrides the mission's path ("onboard" or "pilot").
    """
    path = path or mission.path
    problems = []
    missing = [n for n in mission.params if n not in params]
    if missing:
        problems.append(f"the vehicle has no parameter {', '.join(missing)}")
    try:
        angle_max = profile.angle_max_deg(params)
        yaw_max = profile.yaw_rate_max_dps(params)
    except (KeyError, NotImplementedError):
        return problems + [f"{profile.name}: hexagcs knows no stick limits of this autopilot"]
    loop = params.get(profile.loop_rate_param) if profile.loop_rate_param else None
    if loop and mission.rate_hz > loop:
        problems.append(
            f"rate_hz {mission.rate_hz:g} above the vehicle's loop rate "
            f"({profile.loop_rate_param} {loop:g} Hz)"
        )
    for m in mission.manoeuvres:
        where = f"manoeuvre '{m.name}'"
        if path == "onboard":
            problems += [f"{where}: {p}" for p in profile.sid_problems(m)]
        if m.input == "angle" and m.amplitude > angle_max:
            problems.append(
                f"{where}: amplitude {m.amplitude:g}° above the vehicle's lean limit {angle_max:g}°"
            )
        if (
            path == "pilot"
            and m.input == "rate"
            and m.axis in ("roll", "pitch")
            and not profile.pilot_rate_mode
        ):
            problems.append(
                f"{where}: {profile.name} has no mode whose sticks command the {m.axis} rate "
                '(use input = "angle", or path = "onboard")'
            )
        if (
            path == "pilot"
            and mission.manual_angle
            and m.input == "angle"
            and not profile.pilot_angle_mode
        ):
            problems.append(
                f"{where}: {profile.name} has no angle mode with manual throttle hexagcs "
                "flies (manual_angle = false flies it in the hover mode)"
            )
        if path == "pilot" and m.axis == "yaw" and m.amplitude > yaw_max:
            problems.append(
                f"{where}: {m.amplitude:g}°/s above the yaw rate of full stick ({yaw_max:g}°/s)"
            )
    return problems
