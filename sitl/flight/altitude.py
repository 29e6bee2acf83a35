"""Altitude hold: throttle stick → climb rate → altitude, a cascade P / PI on barometric
altitude, so that scripted campaigns hover hands-off (ALT_HOLD, LAND, SYSTEMID).

Like ArduPilot's ALT_HOLD: the stick's middle band (THR_DZ) holds the altitude, above and
below it commands a climb or descent rate up to PILOT_SPEED_UP/DN. The output is the
virtual throttle Uw around the hover trim THR_HOVER, divided by the tilt so that a banked
vehicle keeps its height.
"""

from __future__ import annotations

import math

from numba import njit

from sitl.params import Param, declare

PARAMS = declare(
    Param(
        "THR_HOVER",
        8.8,
        -100.0,
        100.0,
        "%",
        "virtual throttle Uw that hovers the vehicle (feed-forward of the altitude loop)",
    ),
    Param(
        "THR_DZ",
        0.1,
        0.0,
        0.4,
        "",
        "half-width of the throttle stick's hold band, fraction of the stick range",
    ),
    Param("PILOT_SPEED_UP", 2.5, 0.1, 10.0, "m/s", "climb rate at full stick"),
    Param("PILOT_SPEED_DN", 1.5, 0.1, 10.0, "m/s", "descent rate at zero stick"),
    Param("PSC_POSZ_P", 1.0, 0.0, 10.0, "1/s", "altitude error to climb rate gain"),
    Param("PSC_VELZ_P", 3.0, 0.0, 50.0, "1/s", "climb rate error to acceleration gain"),
    Param("PSC_VELZ_I", 1.0, 0.0, 50.0, "1/s²", "climb rate error integral gain"),
    Param("PSC_ACCZ_K", 25.0, 0.0, 200.0, "%/(m/s²)", "virtual throttle per vertical acceleration"),
    Param("PSC_ACCZ_MAX", 5.0, 0.5, 20.0, "m/s²", "vertical acceleration command limit"),
    Param("LAND_SPEED", 0.5, 0.1, 5.0, "m/s", "descent rate in LAND"),
)


@njit(cache=True)
def climb_from_stick(thr: float, dz: float, up: float, dn: float) -> float:
    """Climb rate (m/s, positive up) from the throttle stick in [0, 1]."""
    lo = 0.5 - dz
    hi = 0.5 + dz
    if thr > hi:
        return up * (thr - hi) / (1.0 - hi)
    if thr < lo:
        return -dn * (lo - thr) / lo
    return 0.0


@njit(cache=True)
def altitude_step(mem, off, alt_tgt, climb_ff, alt, climb, tilt_cos, prm, ts):
    """One step of the altitude cascade; returns Uw (%).

    ``mem[off]`` holds the velocity integrator. ``prm`` = (THR_HOVER, POSZ_P, VELZ_P,
    VELZ_I, ACCZ_K, ACCZ_MAX, ULIM).
    """
    hover, kpos, kvel, kvi, kacc, amax, ulim = (
        prm[0],
        prm[1],
        prm[2],
        prm[3],
        prm[4],
        prm[5],
        prm[6],
    )
    v_tgt = climb_ff + kpos * (alt_tgt - alt)
    ev = v_tgt - climb
    a_cmd = kvel * ev + mem[off]
    if abs(a_cmd) < amax or a_cmd * ev < 0.0:
        mem[off] += kvi * ev * ts
    if a_cmd > amax:
        a_cmd = amax
    elif a_cmd < -amax:
        a_cmd = -amax
    c = max(tilt_cos, 0.5)
    u_w = (hover + 100.0) / c - 100.0 + kacc * a_cmd
    return min(max(u_w, -ulim), ulim)


def hover_uw_from_cos(u_w_level: float, roll: float, pitch: float) -> float:
    """Uw needed to hover at a tilt, with the tilt compensation of :func:`altitude_step`."""
    return (u_w_level + 100.0) / (math.cos(roll) * math.cos(pitch)) - 100.0
