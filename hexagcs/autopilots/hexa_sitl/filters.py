"""hexa-sitl's gyro filters as ``hexagcs filters`` and the joint filter and gain design model
them (docs/sitl.md, "IMU: vibration and onboard filters").

* at the IMU rate (``SCHED_LOOP_HZ`` times the physics steps per period, at least
  ``SIM_RATE_HZ``): the harmonic notch ``INS_HNTCH_*`` (ArduPilot's forms) and the gyro
  low-pass ``INS_GYRO_FILTER``, first order by exact discretisation (``INS_GYRO_FLT_ORD`` 1,
  the thesis's vehicle) or ArduPilot's second-order ``LowPassFilter2p`` (2);
* no error filter, and no D-term low-pass parameter: the D term is the thesis's realizable
  derivative (4.2), filtered through ``ATC_RAT_*_MU`` with the gains.

Its DataFlash log keeps the gyro as ArduCopter's raw IMU logging does (GYR records,
``INS_RAW_LOG_OPT``), read by :mod:`hexagcs.autopilots.arducopter.gyrolog`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from hexagcs.autopilots.arducopter.filters import ArduPilotFilters
from hexagcs.autopilots.base import logged_param as param

#: The vehicle's defaults: SCHED_LOOP_HZ, SIM_RATE_HZ, INS_GYRO_FILTER.
LOOP_HZ, SIM_RATE_HZ, GYRO_FILTER_HZ = 60.0, 500.0, 20.0


def imu_rate(params: Mapping[str, float]) -> float:
    """The IMU's rate (Hz): the loop rate times the physics steps per period."""
    loop = param(params, "SCHED_LOOP_HZ", LOOP_HZ)
    return loop * max(1, math.ceil(param(params, "SIM_RATE_HZ", SIM_RATE_HZ) / loop))


class HexaSitlFilters(ArduPilotFilters):
    """hexa-sitl's filters (see the module docstring): ArduPilot's notch and low-pass
    forms, its own rates and low-pass order, no FLTE/FLTD."""

    name = "hexa-sitl"
    param_roles = (("INS_HNTCH_", "notch"), ("INS_GYRO_FILTER", "gyro"))
    error_filter = False
    dterm_filter = False
    learned_hover_param = ""

    def from_params(self, params: Mapping[str, float], gyro_rate_hz: float, axis: str) -> Any:
        from dataclasses import replace

        fset = super().from_params(params, gyro_rate_hz, axis)
        order = int(param(params, "INS_GYRO_FLT_ORD", 1))
        return replace(
            fset,
            loop_rate_hz=param(params, "SCHED_LOOP_HZ", LOOP_HZ),
            gyro_lpf_hz=param(params, "INS_GYRO_FILTER", GYRO_FILTER_HZ),
            error_lpf_hz=0.0,
            dterm_lpf_hz=0.0,
            gyro_lpf_order=1 if order != 2 else 2,
            notes=(),
        )

    def params(self, fset: Any) -> dict[str, float]:
        out = {"INS_GYRO_FILTER": fset.gyro_lpf_hz}
        for n in fset.notches[:1]:
            out |= self.notch_params(n)
        return out

    def notch_params(self, notch: Any, prefix: str = "INS_HNTCH_") -> dict[str, float]:
        # one harmonic notch, without ArduPilot's options (double notch, loop-rate update)
        return {f"{prefix}ENABLE": 1, f"{prefix}MODE": notch.mode, f"{prefix}FREQ": notch.freq_hz,
                f"{prefix}BW": notch.bandwidth_hz, f"{prefix}ATT": notch.attenuation_db,
                f"{prefix}HMNCS": notch.harmonics, f"{prefix}REF": notch.ref,
                f"{prefix}FM_RAT": notch.min_ratio}  # fmt: skip

    def enabling_params(
        self, new: Mapping[str, float], current: Mapping[str, float]
    ) -> dict[str, float]:
        return {}  # every parameter is always visible

    def reboot_params(self, before: Mapping[str, float], new: Mapping[str, float]) -> list[str]:
        return []  # its filters take every change at the next control period

    def filter_rate(self, params: Mapping[str, float], source: str, fs_log: float) -> float:
        """The IMU rate: GYR records are every IMU sample."""
        return fs_log if source in self.sensor_rate_sources else imu_rate(params)

    def fast_data_warning(self, found: str) -> str:
        return f"{found}: set INS_RAW_LOG_OPT 8 (every IMU sample, pre- and post-filter)"

    def no_pre_filter(self) -> str:
        return "the log has no pre-filter gyro (INS_RAW_LOG_OPT 8 logs both)"
