"""PX4's flight logs (ULog) as ``hexagcs ident LOG`` and ``hexagcs tune --log`` read them: which
topics hold a rate model's input and output, which parameters the rate loop flew with,
what to change when the log is too sparse. Its rate loop is
:mod:`hexagcs.autopilots.px4.controller`."""

from __future__ import annotations

from typing import Any

from hexagcs.autopilots.base import LogSignals, LoopModel, Profile
from hexagcs.autopilots.filtermodel import FilterModel

_GAINS = {"roll": "ROLL", "pitch": "PITCH", "yaw": "YAW"}
_INDEX = {"roll": 0, "pitch": 1, "yaw": 2}


class Px4Log(Profile):
    """A PX4 vehicle as its ULog shows it (hexagcs flies no PX4 campaign through it)."""

    key = "px4"
    name = "PX4"
    loop_rate_param = "IMU_GYRO_RATEMAX"
    rate_output_unit = "1"
    log_kind = "ulog"
    log_format = "ULog"
    log_types = ("vehicle_torque_setpoint", "actuator_controls_0", "vehicle_angular_velocity",
                 "sensor_combined", "vehicle_rates_setpoint",
                 "autotune_attitude_control_status")  # fmt: skip
    log_needs = "vehicle_torque_setpoint/actuator_controls_0 and vehicle_angular_velocity"
    log_loop_rate_param = "IMU_GYRO_RATEMAX"
    saturation_fix = "fly smaller inputs"
    closed_loop_fix = "log vehicle_torque_setpoint (SDLOG_PROFILE bit 3, system identification)"
    coherence_fix = "fly PX4's autotune or sharper stick inputs on this axis"

    def loop_model(self) -> LoopModel:
        from hexagcs.autopilots.px4.controller import Px4Loop

        return Px4Loop()

    def log_signals(self) -> LogSignals:
        from hexagcs.autopilots.px4.signals import PX4_SIGNALS

        return PX4_SIGNALS

    def filter_model(self) -> FilterModel:
        from hexagcs.autopilots.px4.filters import Px4Filters

        return Px4Filters()

    def log_type(self, topic: str) -> str:
        # ULog overrides name a field of an array topic (``xyz[0]``) after the topic.
        return topic.split(".")[0]

    def default_signals(self, log: Any, axis: str) -> Any:
        from hexagcs.logfiles.signals import Signal, SignalChoice, has_fields

        i = _INDEX[axis]
        if has_fields(log, "vehicle_angular_velocity", f"xyz[{i}]"):
            y = Signal("vehicle_angular_velocity", (f"xyz[{i}]",))
        elif has_fields(log, "sensor_combined", f"gyro_rad[{i}]"):
            y = Signal("sensor_combined", (f"gyro_rad[{i}]",))
        else:
            return None
        if has_fields(log, "vehicle_torque_setpoint", f"xyz[{i}]"):
            return SignalChoice(axis, Signal("vehicle_torque_setpoint", (f"xyz[{i}]",)), y, False,
                                "torque set-point (the rate controller's output) → angular rate")  # fmt: skip
        if has_fields(log, "actuator_controls_0", f"control[{i}]"):
            return SignalChoice(axis, Signal("actuator_controls_0", (f"control[{i}]",)), y, False,
                                "actuator_controls_0 (older logs' rate controller output) → rate")  # fmt: skip
        if has_fields(log, "vehicle_rates_setpoint", axis):
            return SignalChoice(axis, Signal("vehicle_rates_setpoint", (axis,)), y, True,
                                "no torque set-point logged: rate set-point → rate (closed loop)")  # fmt: skip
        return None

    def flown_param_names(self, axis: str) -> list[str]:
        a = _GAINS[axis]
        names = [f"MC_{a}RATE_{k}" for k in ("P", "I", "D", "K", "FF")] + [f"MC_{a}_P"]
        return names + ["IMU_GYRO_CUTOFF", "IMU_DGYRO_CUTOFF", "IMU_GYRO_RATEMAX", "SDLOG_PROFILE"]

    def logs_loop_rate(self, params) -> bool:
        # SDLOG_PROFILE bit 3 (system identification) and bit 4 (high rate) log
        # vehicle_torque_setpoint at every run of the rate controller.
        profile = int(params.get("SDLOG_PROFILE", 0))
        return bool(profile & (1 << 3 | 1 << 4))

    def low_rate_fix(self, log: Any) -> str:
        return (
            "add bit 3 (system identification) or bit 4 (high rate) to SDLOG_PROFILE "
            "so PX4 logs the torque set-point and the angular velocity fast"
        )
