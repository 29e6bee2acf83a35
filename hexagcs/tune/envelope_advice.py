"""What each autopilot can use from the plant identified across the envelope.

The input is one row per operating point: its hover throttle (0..1 of the output range),
its battery voltage and the plant gain identified there above the motors' pole, K/T_p of
the P1DI (G ≈ K/(T_p s²) where the rate loop crosses over, well above 1/(2π T_p); K alone
moves 3.3 times from 25 % to 75 % throttle on hexa-sitl, K/T_p 2.3 times, the motors being
faster at higher speed), roll and pitch averaged after each is taken relative to its own
mean, so that axes of different inertia weigh alike.
Each autopilot's profile turns the fits of :mod:`hexagcs.tune.thrust_curve` into its own
parameters (``Profile.envelope_advice``):

``hexagcs/autopilots/<autopilot>/envelope.py`` (hexa-sitl: its onboard gain schedule;
ArduCopter: its thrust curve and battery scaling; PX4: its thrust model factor).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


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


def columns(points: Sequence[EnvelopePoint]):
    return (
        [p.throttle for p in points],
        [p.battery_v for p in points],
        [p.gain for p in points],
    )
