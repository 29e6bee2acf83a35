"""Flight modes, scheduling and failsafe settings.

Mode numbers are ArduCopter's so that MAVProxy and QGroundControl show and set them by
name: STABILIZE 0 (the thesis's mode: manual throttle through (4.11), angle sticks, yaw-rate
stick), ALT_HOLD 2 (throttle stick = climb rate, barometric altitude held), LAND 9 (holds the
horizontal position where it began, descends at LAND_SPEED, disarms on the ground), LOITER 5 (ALT_HOLD plus horizontal
position hold; the sticks move the held position; position from a perfect GPS) and SYSTEMID 25 (altitude held while the
onboard excitation of :mod:`sitl.flight.excitation` runs; unlike ArduCopter's it may be
entered from ALT_HOLD too, so campaigns can run hands-off).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from sitl.params import Param, declare

STABILIZE = 0
ALT_HOLD = 2
LOITER = 5
LAND = 9
SYSTEMID = 25
MODE_NAMES = {
    STABILIZE: "STABILIZE",
    ALT_HOLD: "ALT_HOLD",
    LOITER: "LOITER",
    LAND: "LAND",
    SYSTEMID: "SYSTEMID",
}
MODE_NUMBERS = {v: k for k, v in MODE_NAMES.items()}

PARAMS = declare(
    Param(
        "SCHED_LOOP_HZ",
        60,
        20,
        400,
        "Hz",
        "rate of the onboard control loop (§4.3: ≈60 Hz)",
        integer=True,
    ),
    Param(
        "SIM_RATE_HZ",
        500,
        100,
        4000,
        "Hz",
        "minimum physics rate; the physics takes a whole number of steps per control period",
        integer=True,
    ),
    Param("ARMING_CHECK", 1, 0, 1, "", "pre-arm checks on (1) or off (0)", integer=True),
    Param(
        "DISARM_DELAY",
        10,
        0,
        127,
        "s",
        "disarm after this long landed at idle (0 = never)",
        integer=True,
    ),
    Param(
        "FS_THR_ENABLE",
        1,
        0,
        1,
        "",
        "RC-loss failsafe: 1 levels, descends (LAND) and disarms on the ground",
        integer=True,
    ),
    Param(
        "RC_OVERRIDE_TIME",
        3.0,
        -1.0,
        120.0,
        "s",
        "RC override timeout; the vehicle has no receiver, so this is also the radio "
        "failsafe's timeout (−1 never times out: the override then ends when its ground "
        "station's heartbeat has been silent for FS_GCS_TIMEOUT)",
    ),
    Param("FS_GCS_ENABLE", 0, 0, 1, "", "ground-station heartbeat failsafe: 1 lands", integer=True),
    Param(
        "FS_CRASH_CHECK",
        1,
        0,
        1,
        "",
        "crash check: 1 disarms a vehicle on the ground whose attitude error stays beyond "
        "30° for 2 s while it is not accelerating (ArduCopter's)",
        integer=True,
    ),
    Param("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "s", "ground-station heartbeat timeout"),
    Param(
        "SYSID_MYGCS",
        255,
        1,
        255,
        "",
        "system id of the ground station: only its RC_CHANNELS_OVERRIDE, MANUAL_CONTROL "
        "and heartbeats (for FS_GCS_*) are used",
        integer=True,
    ),
    Param("LOG_SIM_TRUTH", 1, 0, 1, "", "log the simulation truth (SIMT records)", integer=True),
)


def rates_for(p: Mapping[str, float]) -> tuple[float, int, float]:
    """Control rate (Hz), physics steps per control period and the physics step (s).

    The physics takes a whole number of steps per control period, at least
    ``SIM_RATE_HZ``, so the controller's zero-order hold is exact.
    """
    control_hz = float(p["SCHED_LOOP_HZ"])
    nsub = max(1, math.ceil(float(p["SIM_RATE_HZ"]) / control_hz))
    return control_hz, nsub, 1.0 / control_hz / nsub
