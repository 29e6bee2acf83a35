"""Continuous PID gains → the vehicle's rate-controller parameters, and the gains file.

The onboard rate controller takes its error in rad/s and outputs virtual control in
percent (−100…100), the same units as the identified model, so the gains map 1:1. Per axis
X in {RLL, PIT, YAW}:

===================  ===========  ==================================================
``ATC_RAT_X_P``      %/(rad/s)    KP
``ATC_RAT_X_I``      %/rad        KI
``ATC_RAT_X_D``      %·s/rad      KD
``ATC_RAT_X_MU``     rad/%        µ of (4.2); the derivative filter constant Tf = D·µ s
``ATC_RAT_X_IMAX``   %            limit of the integral term
``ATC_RAT_X_SPW``    —            set-point weight of the derivative (1: error, 0: y)
``ATC_RAT_X_SPP``    —            set-point weight of the proportional term (1: error)
===================  ===========  ==================================================

The design has a perfect derivative; a filter is needed to fly it. The gains file sets
MU = Tf/KD for a chosen Tf (default 2/60 s, two samples of the 60 Hz loop: short against
the dominant time constants, long enough to smooth gyro noise).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from hexagcs import paramfile
from hexagcs.errors import UsageError
from sitl.flight import attitude, modes, rate_gains
from sitl.params import Param

AXES = dict(zip(("roll", "pitch", "yaw"), rate_gains.AXES, strict=True))

DEFAULT_TF = 2.0 / 60.0

# The vehicle's own declarations are the one source of names, defaults and accepted ranges
# (roll/pitch P 10, D 20; yaw P 60, D 120; I 0; MU 0.001; ATC_OUT_MAX 50 %; 60 Hz loop).
DECLARED: dict[str, Param] = {
    p.name: p for p in (*attitude.PARAMS, *modes.PARAMS) if p.name.startswith(("ATC_", "SCHED_"))
}
DEFAULTS: dict[str, float] = {name: float(p.default) for name, p in DECLARED.items()}


@dataclass(frozen=True)
class OnboardGains:
    """The parameters of one axis's rate PID, in the vehicle's units.

    The gain fields are the vehicle's :data:`sitl.flight.rate_gains.KEYS` in lower case,
    in the same order.
    """

    axis: str
    p: float
    i: float
    d: float
    mu: float
    imax: float
    spw: float
    spp: float = 1.0

    @property
    def tf(self) -> float:
        """Derivative filter time constant Tf = D·µ (s)."""
        return self.d * self.mu

    def params(self) -> dict[str, float]:
        x = axis_code(self.axis)
        return {rate_gains.param_name(x, k): getattr(self, k.lower()) for k in rate_gains.KEYS}


def axis_code(axis: str) -> str:
    """'roll' → 'RLL' etc.; the codes themselves are accepted too."""
    a = axis.strip().lower()
    if a in AXES:
        return AXES[a]
    if a.upper() in AXES.values():
        return a.upper()
    raise UsageError(f"unknown axis {axis!r} (roll, pitch, yaw)")


def axis_name(axis: str) -> str:
    code = axis_code(axis)
    return next(k for k, v in AXES.items() if v == code)


def default_gain(axis: str, key: str) -> float:
    """The vehicle's default of one rate gain, e.g. ``default_gain("roll", "IMAX")``."""
    return DEFAULTS[rate_gains.param_name(axis_code(axis), key)]


def onboard_gains(
    kp: float,
    ki: float,
    kd: float,
    axis: str,
    *,
    tf: float = DEFAULT_TF,
    imax: float | None = None,
    spw: float = 1.0,
    spp: float = 1.0,
) -> OnboardGains:
    """Map continuous gains (chapter 6) onto one axis's onboard parameters.

    ``tf`` is the derivative filter time constant in seconds; MU = tf/KD. Without a
    derivative (KD = 0) MU has no effect and keeps its default. ``imax`` (%) defaults to
    the vehicle's default integrator limit. ``spw`` and ``spp`` are the set-point weights
    of the derivative and of the proportional term (:mod:`sitl.flight.pid`).
    """
    if imax is None:
        imax = default_gain(axis, "IMAX")
    if not (tf >= 0 and math.isfinite(tf)):
        raise UsageError(f"derivative filter time constant must be ≥ 0 s, got {tf}")
    if not (imax >= 0 and math.isfinite(imax)):
        raise UsageError(f"integrator limit must be ≥ 0 %, got {imax}")
    for w in (spw, spp):
        if not 0.0 <= w <= 1.0:
            raise UsageError(f"set-point weight must be in [0, 1], got {w}")
    mu = tf / kd if kd != 0 else default_gain(axis, "MU")
    return OnboardGains(
        axis_name(axis), float(kp), float(ki), float(kd), mu, imax, float(spw), float(spp)
    )


def gains_from_params(params: Mapping[str, float], axis: str) -> OnboardGains:
    """Read one axis's gains back from a parameter set (missing names: vehicle defaults)."""
    x = axis_code(axis)
    values = {}
    for key in rate_gains.KEYS:
        name = rate_gains.param_name(x, key)
        values[key.lower()] = float(params.get(name, DEFAULTS[name]))
    return OnboardGains(axis_name(axis), **values)


def refusals(gains: OnboardGains) -> list[str]:
    """Why the vehicle would refuse these values (its declared ranges); empty when none."""
    out = []
    for name, value in gains.params().items():
        reason = DECLARED[name].check(value) if name in DECLARED else None
        if reason is not None:
            out.append(reason)
    return out


def write_gains_file(path: str | Path, gains: OnboardGains, comments: Iterable[str] = ()) -> None:
    """Write one axis's gains as a MAVProxy ``.param`` file with ``# comments`` on top."""
    paramfile.save(path, gains.params(), comments)
