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
    Param(
        "PSC_POSXY_P",
        0.5,
        0.0,
        5.0,
        "1/s",
        "horizontal position error to velocity gain (LOITER, and System ID with SID_POSHOLD)",
    ),
    Param("PSC_VELXY_P", 1.0, 0.0, 10.0, "1/s", "horizontal velocity error to acceleration gain"),
    Param(
        "LOIT_SPEED",
        5.0,
        0.5,
        20.0,
        "m/s",
        "LOITER: horizontal speed at full stick and speed limit of the position loop",
    ),
    Param("LOIT_ANG_MAX", 15.0, 1.0, 45.0, "deg", "lean angle limit of the position loop"),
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


@njit(cache=True)
def position_step(mem, off, n, e, vn, ve, yaw, stick_fwd, stick_right, prm, ts):
    """Horizontal position hold: returns (roll, pitch) commands in rad.

    ``mem[off:off+3]`` = (active, target N, target E); the target is taken where the hold
    starts and moves with the sticks (body-frame velocity commands). ``prm`` = (POSXY_P,
    VELXY_P, LOIT_SPEED, angle limit rad, gain scale, g). A P on position then a P on
    velocity give the acceleration, which a small lean angle produces.
    """
    kp, kv, vmax, amax_ang, scale, g = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    if mem[off] < 0.5:
        mem[off] = 1.0
        mem[off + 1] = n
        mem[off + 2] = e
    cy, sy = math.cos(yaw), math.sin(yaw)
    mem[off + 1] += ts * vmax * (cy * stick_fwd - sy * stick_right)
    mem[off + 2] += ts * vmax * (sy * stick_fwd + cy * stick_right)
    # Keep the target within reach so a long stick input cannot run away with it.
    dn = mem[off + 1] - n
    de = mem[off + 2] - e
    leash = 2.0 * vmax / max(kp, 1e-3)
    d = math.sqrt(dn * dn + de * de)
    if d > leash:
        mem[off + 1] = n + dn * leash / d
        mem[off + 2] = e + de * leash / d
        dn, de = dn * leash / d, de * leash / d
    vtn = scale * kp * dn
    vte = scale * kp * de
    vt = math.sqrt(vtn * vtn + vte * vte)
    if vt > vmax:
        vtn, vte = vtn * vmax / vt, vte * vmax / vt
    an = scale * kv * (vtn - vn)
    ae = scale * kv * (vte - ve)
    a_fwd = cy * an + sy * ae
    a_right = -sy * an + cy * ae
    pitch = -math.atan(a_fwd / g)
    roll = math.atan(a_right / g)
    pitch = min(max(pitch, -amax_ang), amax_ang)
    roll = min(max(roll, -amax_ang), amax_ang)
    return roll, pitch
