"""What one drawn vehicle did with the gains: step, doublet, hover, stability, limits.

Rates and angles are the simulator's true ones (what the airframe did, not what its
sensors said). Step metrics follow :func:`hexagcs.tune.analysis.step_metrics` (rise 10-90 %,
overshoot over the reference), except that the settling band is ±5 % here: with sensor
noise, wind and turbulence a true rate never stays within ±2 % of a 20°/s step.

The **height lost** is how far the vehicle sank below its start (m): a vehicle near the top
of its rotors' range gives the attitude the thrust its height needs, and sinks.

A flight is **stable** when nothing diverged: every state finite, no attitude beyond 90°,
never down on the ground, and over the last 2 s no rate above 100°/s and no attitude
beyond 45° (a limit cycle or a slow runaway fails here, a hover in turbulence does not).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

SETTLE_BAND = 0.05
TAIL_S = 2.0
TAIL_RATE_MAX_DPS = 100.0
TAIL_ANGLE_MAX_DEG = 45.0
FLIP_DEG = 90.0

_RATE = {"roll": "true_p", "pitch": "true_q", "yaw": "true_r"}
_OUT = {"roll": "up", "pitch": "uq", "yaw": "ur"}


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def step_row(t: np.ndarray, y: np.ndarray, final: float) -> dict[str, float | None]:
    """Overshoot (%), rise and settling time (s) of a step of height ``final``."""
    from hexagcs.tune.analysis import step_metrics

    m = step_metrics(t - t[0], y, final)
    yn = y / final
    outside = np.flatnonzero(np.abs(yn - 1.0) > SETTLE_BAND)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == yn.size - 1 or not np.all(np.isfinite(yn)):
        settling = math.inf
    else:
        settling = float(t[outside[-1] + 1] - t[0])
    overshoot = m.overshoot_pct if np.all(np.isfinite(yn)) else math.inf
    return {
        "overshoot_pct": _finite(overshoot),
        "rise_s": _finite(m.rise_s),
        "settling_s": _finite(settling),
    }


def flight_metrics(res, plan) -> dict[str, Any]:
    """The metrics row of one flown plan (``res``: :class:`sitl.headless.SimResult`)."""
    t = res.t
    out_max = float(res.params["ATC_OUT_MAX"])
    amp = math.radians(plan.step_dps)
    row: dict[str, Any] = {}
    for s in plan.segments():
        sel = (t >= s.t0) & (t < s.t1)
        if s.kind == "step":
            y = res[_RATE[s.axis]][sel]
            row.update({f"{s.axis}_{k}": v for k, v in step_row(t[sel], y, amp).items()})
        elif s.kind == "doublet":
            y = res[_RATE[s.axis]][sel]
            peak = float(np.max(np.abs(y))) / amp if y.size else math.nan
            row[f"{s.axis}_doublet_peak"] = _finite(peak)
        else:
            ang = np.degrees(np.hypot(res["true_roll"][sel], res["true_pitch"][sel]))
            rate = np.degrees(np.sqrt(res["true_p"][sel] ** 2 + res["true_q"][sel] ** 2))
            row["hover_rms_angle_deg"] = _finite(float(np.sqrt(np.mean(ang**2))))
            row["hover_rms_rate_dps"] = _finite(float(np.sqrt(np.mean(rate**2))))
    for ax in plan.axes:
        u = np.abs(res[_OUT[ax]])
        row[f"{ax}_saturation_pct"] = float(np.mean(u >= 0.999 * out_max) * 100.0)
    roll, pitch = np.degrees(res["true_roll"]), np.degrees(res["true_pitch"])
    tilt = np.maximum(np.abs(roll), np.abs(pitch))
    finite = bool(np.all(np.isfinite(res.rec)))
    peak = float(np.max(tilt)) if finite else math.inf
    row["peak_angle_deg"] = _finite(peak)
    row["drift_m"] = _finite(float(np.hypot(res["x"][-1], res["y"][-1])))
    height = -res["z"]  # z points down
    row["height_lost_m"] = _finite(float(height[0] - np.min(height)))
    tail = t >= t[-1] - TAIL_S
    rates = np.degrees(np.abs(np.stack([res["true_p"], res["true_q"], res["true_r"]])))
    grounded = bool(np.any(res["on_ground"] > 0.5))
    row["stable"] = bool(
        finite
        and peak < FLIP_DEG
        and not grounded
        and float(np.max(rates[:, tail])) < TAIL_RATE_MAX_DPS
        and float(np.max(tilt[tail])) < TAIL_ANGLE_MAX_DEG
    )
    return row
