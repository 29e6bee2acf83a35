"""The layout of one axis's rate-PID gains, shared by every place that stores or reads them.

The gains of a rate loop travel as seven numbers: the ``ATC_RAT_<AXIS>_<KEY>`` parameters,
one block of the kernel's controller vector per axis (:mod:`sitl.fast.layout`), the
argument of :func:`sitl.flight.attitude.rate_loop` and the ground's ``OnboardGains``.
:data:`KEYS` is their one order; the ``RG_*`` indices name the slots (plain integers, so
the compiled kernel reads them as constants).
"""

from __future__ import annotations

#: Axis codes of the rate loops, in the order of their blocks (roll, pitch, yaw).
AXES = ("RLL", "PIT", "YAW")

#: Parameter suffixes in slot order: K_P, K_I, K_D (4.5), µ of (4.2), integrator limit,
#: set-point weights of the derivative and of the proportional term (:mod:`sitl.flight.pid`).
KEYS = ("P", "I", "D", "MU", "IMAX", "SPW", "SPP")
(RG_P, RG_I, RG_D, RG_MU, RG_IMAX, RG_SPW, RG_SPP) = range(len(KEYS))
RG_SIZE = len(KEYS)


def param_name(axis: str, key: str) -> str:
    """``("RLL", "P")`` → ``"ATC_RAT_RLL_P"``."""
    return f"ATC_RAT_{axis}_{key}"


def param_names(axis: str) -> tuple[str, ...]:
    """The seven parameter names of ``axis`` (a code of :data:`AXES`) in slot order."""
    return tuple(param_name(axis, key) for key in KEYS)
