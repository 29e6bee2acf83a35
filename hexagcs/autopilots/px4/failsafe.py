"""What PX4 does when the ground station that flies it vanishes, and what hexagcs sets so
that it lands.

A ground station flying PX4 sends it two things: MANUAL_CONTROL (its sticks) and HEARTBEAT.
PX4 watches both (PX4 v1.15, parameter reference and commander's failsafe table):

- **Manual-control loss**: no MANUAL_CONTROL for ``COM_RC_LOSS_T`` (0.5 s by default)
  while the sticks are an input (``COM_RC_IN_MODE`` 0–3, not 4 "disabled"). Action
  ``NAV_RCL_ACT`` (1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm; default 2, Return,
  which first climbs to ``RTL_RETURN_ALT``), after ``COM_FAIL_ACT_T`` in Hold. It is the
  failsafe of the stick modes (MANUAL, STABILIZED, ACRO, ALTCTL, POSCTL); in AUTO and
  OFFBOARD it is ignored for the modes set in ``COM_RCL_EXCEPT`` (bit 0 Mission, 1 Hold,
  2 Offboard).
- **Data-link loss**: no ground-station HEARTBEAT for ``COM_DL_LOSS_T`` (10 s). Action
  ``NAV_DLL_ACT``, **0 (disabled) by default**: a vehicle hovering in Hold without stick
  input would hover on until its battery fails.
- **Offboard loss**: no OFFBOARD set-point for ``COM_OF_LOSS_T``; action
  ``COM_OBL_RC_ACT`` (0 Position mode by default, which without sticks falls back on the
  manual-control loss action).

For a flight flown from the ground hexagcs therefore sets every one of these actions to
Land (``NAV_RCL_ACT`` 3, ``NAV_DLL_ACT`` 3, ``COM_OBL_RC_ACT`` 4), clears
``COM_RCL_EXCEPT`` so no mode ignores the loss of its sticks, and makes sure the
ground station's MANUAL_CONTROL is an input (``COM_RC_IN_MODE`` 0 "RC only" or 4
"disabled" become 2, RC with MAVLink as the fallback). The vehicle's values come back
after the flight. The timeouts stay the vehicle's: PX4's SITL scales them by its
``PX4_SIM_SPEED_FACTOR``.
"""

from __future__ import annotations

from collections.abc import Mapping

#: NAV_RCL_ACT / NAV_DLL_ACT value "Land mode"; COM_OBL_RC_ACT's is 4.
LAND = 3
OFFBOARD_LOSS_LAND = 4
#: COM_RC_IN_MODE values under which MANUAL_CONTROL is no input, and the one used instead.
NO_MAVLINK_STICKS = (0, 4)
RC_WITH_MAVLINK_FALLBACK = 2

#: Vehicle seconds per wall second above which the vehicle is a fast SITL, and the wall
#: seconds it then waits armed on the ground for the take-off.
FAST_VEHICLE = 2.0
PREFLIGHT_DISARM_WALL_S = 10.0
#: Vehicle seconds per wall second above which the vehicle is a SITL faster than real
#: time, and the wall seconds without sticks after which it then lands (COM_RC_LOSS_T, at
#: most its parameter's limit; measured at 2x: a 0.5 s pause of a loaded ground station
#: sent the vehicle into Hold mid-campaign).
SIMULATED = 1.2
STICK_LOSS_WALL_S = 2.0
COM_RC_LOSS_T_MAX = 35.0

FLIGHT_SETTINGS: dict[str, float] = {
    "NAV_RCL_ACT": float(LAND),
    "NAV_DLL_ACT": float(LAND),
    "COM_OBL_RC_ACT": float(OFFBOARD_LOSS_LAND),
    "COM_RCL_EXCEPT": 0.0,
}


def flight_params(params: Mapping[str, float], speed: float = 1.0) -> dict[str, float]:
    """The settings above that differ from the vehicle's ``params`` (see the module
    docstring); a parameter the vehicle does not have is left out.

    ``speed`` is the vehicle's seconds per wall second. Faster than :data:`SIMULATED`,
    the manual-control loss waits :data:`STICK_LOSS_WALL_S` of wall time. Armed on the ground, PX4 disarms
    after ``COM_DISARM_PRFLT`` (10 s) of its own time without a take-off: in a SITL ten
    times faster than real time that is one wall second, less than a loaded ground
    station took to send the climb (measured: disarmed twice before it rose). Faster
    than :data:`FAST_VEHICLE` it gets :data:`PREFLIGHT_DISARM_WALL_S` of wall time.
    """
    wanted = dict(FLIGHT_SETTINGS)
    mode = params.get("COM_RC_IN_MODE")
    if mode is not None and int(mode) in NO_MAVLINK_STICKS:
        wanted["COM_RC_IN_MODE"] = float(RC_WITH_MAVLINK_FALLBACK)
    loss = params.get("COM_RC_LOSS_T")
    if speed > SIMULATED and loss is not None and 0.0 < loss < STICK_LOSS_WALL_S * speed:
        # A loaded ground station far slower than its vehicle paused its sticks for more
        # than half a second of wall time (measured: 0.57 s at 10x), which PX4's SITL had
        # scaled COM_RC_LOSS_T to, and the failsafe landed it mid-campaign.
        wanted["COM_RC_LOSS_T"] = min(round(STICK_LOSS_WALL_S * speed, 1), COM_RC_LOSS_T_MAX)
    prflt = params.get("COM_DISARM_PRFLT")
    if speed > FAST_VEHICLE and prflt is not None and 0.0 < prflt < PREFLIGHT_DISARM_WALL_S * speed:
        wanted["COM_DISARM_PRFLT"] = round(PREFLIGHT_DISARM_WALL_S * speed, 1)
    return {n: v for n, v in wanted.items() if n in params and params[n] != v}
