"""Manoeuvre signals for the two ways of flying a mission.

The signals are those of the onboard excitation (:mod:`sitl.flight.excitation`, thesis
§5.2.1: exponential chirp with a full period of its lowest frequency first, Gaussian
noise as a fraction of the amplitude; two-sided doublet; step; Schroeder multisine), so
a manoeuvre flown by the ground station's sticks and one flown onboard carry the same
input.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from hexagcs.autopilots.base import Profile
from hexagcs.campaigns.mission import SID_SIGNAL, Manoeuvre
from sitl.flight import excitation as ex


def signal(m: Manoeuvre, t: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
    """The manoeuvre's input at times ``t`` (s from its start), in its own units
    (deg for angles, deg/s for rates, % for outputs)."""
    return ex.generate(
        SID_SIGNAL[m.signal],
        t,
        m.amplitude,
        m.f_start_hz,
        m.f_stop_hz,
        m.duration_s,
        m.fade_s,
        m.fade_s,
        m.pulse_s,
        m.noise,
        rng,
    )


def onboard_params(m: Manoeuvre, profile: Profile) -> dict[str, float]:
    """SID_* parameter values that make the onboard excitation of the autopilot of
    ``profile`` fly ``m``, all groups merged."""
    out: dict[str, float] = {}
    for group in profile.sid_param_groups(m):
        out.update(group)
    return out


def stick_value(m: Manoeuvre, value: float, params: Mapping[str, float], profile: Profile) -> float:
    """Stick deflection in [−1, 1] that commands ``value`` on the pilot path.

    Roll and pitch sticks command angle (full stick = the autopilot's lean limit), the yaw
    stick commands yaw rate (full stick = its pilot yaw rate), as STABILIZE/ALT_HOLD do.
    A rate manoeuvre on an autopilot with a rate mode (:func:`flies_in_rate_mode`) is
    flown there, with that mode's stick curve (``profile.rate_stick``).
    """
    if flies_in_rate_mode(m, profile):
        return profile.rate_stick(m.axis, value, params)
    full = profile.yaw_rate_max_dps(params) if m.axis == "yaw" else profile.angle_max_deg(params)
    return float(min(max(value / full, -1.0), 1.0))


def flies_in_rate_mode(m: Manoeuvre, profile: Profile) -> bool:
    """True when the pilot path flies ``m`` in the autopilot's rate mode (ACRO): a rate
    manoeuvre on a vehicle that has one."""
    return m.input == "rate" and bool(profile.pilot_rate_mode)


def manual_mode(m: Manoeuvre, profile: Profile, manual_angle: bool = False) -> str:
    """The mode with manual throttle the pilot path flies ``m`` in ("" for the hover mode):
    the rate mode for a rate manoeuvre (:func:`flies_in_rate_mode`), the angle mode
    (``profile.pilot_angle_mode``, STABILIZE) for an angle manoeuvre of a mission with
    ``manual_angle``."""
    if flies_in_rate_mode(m, profile):
        return profile.pilot_rate_mode
    if manual_angle and m.input == "angle" and m.axis != "yaw":
        return profile.pilot_angle_mode
    return ""


STICK_INDEX = {"roll": 0, "pitch": 1, "yaw": 2}


def to_si(m: Manoeuvre, value: np.ndarray | float):
    """Manoeuvre units → SI: degrees and deg/s to rad and rad/s; % unchanged."""
    return value if m.input == "output" else np.radians(value)


def describe(m: Manoeuvre) -> str:
    unit = {"angle": "°", "rate": "°/s", "output": " %"}[m.input]
    band = (
        f" {m.f_start_hz:g}–{m.f_stop_hz:g} Hz"
        if m.signal in ("chirp", "multisine")
        else f" pulses {m.pulse_s:g} s"
        if m.signal == "doublet"
        else ""
    )
    return (
        f"{m.name}: {m.signal}{band}, {m.amplitude:g}{unit} on the {m.axis} {m.input}, "
        f"{m.length_s:g} s ({m.use})"
    )
