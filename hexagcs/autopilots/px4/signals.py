"""Where PX4's ULog keeps a campaign dataset's signals (topics and fields as
:meth:`hexagcs.logfiles.FlightLog.tables` names them)."""

from __future__ import annotations

from hexagcs.autopilots.base import LogSignals

_AXES = ("roll", "pitch", "yaw")

#: ``vehicle_torque_setpoint.xyz[i]`` (the rate controller's output, normalised ±1) →
#: ``vehicle_angular_velocity.xyz[i]`` (rad/s); the rate set-points of
#: ``vehicle_rates_setpoint`` (rad/s); the attitude ``vehicle_attitude`` and its set-point
#: ``vehicle_attitude_setpoint`` as Euler angles (rad) that :mod:`hexagcs.logfiles.ulog`
#: derives from their quaternions (``q``, ``q_d``) where the log has no Euler fields. PX4 flies no
#: onboard excitation hexagcs starts, so there is no excitation topic: the windows are
#: the ones the campaign timed. Its mixer (the control allocator) is no fixed linear map
#: hexagcs fits, so u is taken as logged.
PX4_SIGNALS = LogSignals(
    u={a: ("vehicle_torque_setpoint", f"xyz[{i}]") for i, a in enumerate(_AXES)},
    u_unit="1",
    y={a: ("vehicle_angular_velocity", f"xyz[{i}]") for i, a in enumerate(_AXES)},
    y_scale=1.0,
    angle={a: ("vehicle_attitude", a) for a in _AXES},
    ref_angle={a: ("vehicle_attitude_setpoint", f"{a}_body") for a in _AXES},
    ref_rate={a: ("vehicle_rates_setpoint", a) for a in _AXES},
    truth={},
    angle_scale=1.0,
    excitation=None,
    excitation_axis=None,
)
