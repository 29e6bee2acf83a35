"""What each autopilot can use from the plant identified across the envelope.

The input is one row per operating point: its hover throttle (0..1 of the output range),
its battery voltage and the plant gain identified there above the motors' pole, K/T_p of
the P1DI (G ≈ K/(T_p s²) where the rate loop crosses over, well above 1/(2π T_p); K alone
moves 3.3 times from 25 % to 75 % throttle on hexa-sitl, K/T_p 2.3 times, the motors being
faster at higher speed), roll and pitch averaged after each is taken relative to its own
mean, so that axes of different inertia weigh alike.
Each autopilot's profile turns the fits of :mod:`hexagcs.tune.thrust_curve` into its own
parameters (``Profile.envelope_advice``):

- hexa-sitl: its onboard gain schedule ``ATC_GS_*`` (:mod:`sitl.flight.schedule`), the
  reference point being the mission's own (where the rate gains were tuned);
- ArduCopter: ``MOT_THST_EXPO`` and ``MOT_SPIN_MIN`` from the quadratic thrust curve and
  ``MOT_BAT_VOLT_MAX``/``MIN`` from the batteries flown (its thrust linearisation then
  divides out the curve and the battery, so the rate loop sees one plant gain);
- PX4: ``THR_MDL_FAC`` from the curve with PX4's idle as its start (PX4 accepts 0..1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hexagcs.errors import HexaError
from hexagcs.tune.thrust_curve import fit_gain_schedule, fit_thrust_curve


@dataclass(frozen=True)
class EnvelopePoint:
    """One operating point: throttle (0..1), battery (V), relative plant gain, name."""

    name: str
    throttle: float
    battery_v: float
    gain: float


def points_from_report(report: dict, axes: Sequence[str] = ("roll", "pitch")) -> list:
    """:class:`EnvelopePoint` per point of an envelope report (``envelope_report``).

    Each axis's identified gains are divided by their mean over the points that have the
    axis; a point's gain is the mean over its axes. Points without a throttle or battery
    are left out (the caller says so).
    """
    per_axis: dict[str, dict[str, float]] = {}
    for name, p in report["points"].items():
        for ax, row in p["axes"].items():
            if ax in axes:
                # K/T_p: the gain above the motors' pole, where the rate loop crosses over
                per_axis.setdefault(ax, {})[name] = float(row["identified"]["hf_gain"])
    rel: dict[str, list[float]] = {}
    for by_point in per_axis.values():
        mean = float(np.mean(list(by_point.values())))
        for name, g in by_point.items():
            rel.setdefault(name, []).append(g / mean)
    out = []
    for name, gains in rel.items():
        p = report["points"][name]
        if p.get("throttle") is None or p.get("battery_v") is None:
            continue
        out.append(EnvelopePoint(name, p["throttle"], p["battery_v"], float(np.mean(gains))))
    return out


def _columns(points: Sequence[EnvelopePoint]):
    return (
        [p.throttle for p in points],
        [p.battery_v for p in points],
        [p.gain for p in points],
    )


def hexa_sitl_advice(points: Sequence[EnvelopePoint], reference: str) -> dict:
    """``ATC_GS_*`` for hexa-sitl's schedule, factor 1 at the ``reference`` point."""
    ref = next((p for p in points if p.name == reference), None)
    if ref is None:
        raise HexaError(f"envelope: the reference point '{reference}' has no throttle or battery")
    fit = fit_gain_schedule(*_columns(points), thr_ref=ref.throttle, v_ref=ref.battery_v)
    params = {
        "ATC_GS_ENABLE": 1.0,
        "ATC_GS_THR_REF": round(ref.throttle, 4),
        "ATC_GS_V_REF": round(ref.battery_v, 3),
        "ATC_GS_C1": round(fit.c1, 4),
        "ATC_GS_C2": round(fit.c2, 4),
        "ATC_GS_VEXP": round(float(np.clip(fit.vexp, 0.0, 3.0)), 3),
    }
    notes = [f"schedule fits the identified gains within {100 * fit.rms_rel:.1f} % RMS"]
    return {"params": params, "fit": fit.to_dict(), "notes": notes}


def arducopter_advice(points: Sequence[EnvelopePoint]) -> dict:
    """``MOT_THST_EXPO``, ``MOT_SPIN_MIN`` and, with two batteries, ``MOT_BAT_VOLT_*``."""
    a, v, g = _columns(points)
    free_spin = len(points) >= 3
    fit = fit_thrust_curve(a, v, g, spin_min=None if free_spin else 0.0)
    params = {"MOT_THST_EXPO": round(fit.expo, 3)}
    notes = [
        f"quadratic thrust curve fits the identified gains within {100 * fit.rms_rel:.1f} % RMS"
    ]
    if free_spin:
        params["MOT_SPIN_MIN"] = round(fit.spin_min, 3)
    if fit.expo < 0.25:
        notes.append(
            "MOT_THST_EXPO below ArduPilot's documented 0.25: the thrust flattens with "
            "throttle (ArduCopter accepts down to -1)"
        )
    if np.ptp(v) > 0.03 * max(v):
        params["MOT_BAT_VOLT_MAX"] = round(max(v), 2)
        params["MOT_BAT_VOLT_MIN"] = round(min(v), 2)
    else:
        notes.append("one battery voltage flown: MOT_BAT_VOLT_MAX/MIN not fitted")
    return {"params": params, "fit": fit.to_dict(), "notes": notes}


def px4_advice(points: Sequence[EnvelopePoint]) -> dict:
    """``THR_MDL_FAC`` (0..1), the curve starting at PX4's idle output."""
    fit = fit_thrust_curve(*_columns(points), spin_min=0.0)
    fac = float(np.clip(fit.expo, 0.0, 1.0))
    notes = [
        f"quadratic thrust curve fits the identified gains within {100 * fit.rms_rel:.1f} % RMS"
    ]
    if fit.expo < 0.0:
        notes.append(
            f"the fitted factor {fit.expo:.2f} is below 0 (thrust flattening with throttle), "
            "which THR_MDL_FAC cannot express: 0 (linear) set"
        )
    return {"params": {"THR_MDL_FAC": round(fac, 3)}, "fit": fit.to_dict(), "notes": notes}
