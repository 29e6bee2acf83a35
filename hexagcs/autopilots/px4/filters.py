"""PX4's gyro filters as ``hexagcs filters`` models them, and where its ULog keeps the gyro.

* at the gyro rate (the sensor's, which its parameters do not hold): the gyro low-pass
  ``IMU_GYRO_CUTOFF`` (``LowPassFilter2p``), the static notches ``IMU_GYRO_NF0_FRQ``/``_BW``
  and ``IMU_GYRO_NF1_*`` (``NotchFilter``), and on the D term only the second-order
  low-pass of the angular acceleration ``IMU_DGYRO_CUTOFF``;
* no filter at the loop rate (``IMU_GYRO_RATEMAX``): its rate controller filters no error.

The gyro is ``sensor_gyro`` (pre-filter), else ``vehicle_angular_velocity`` (post-filter), at
their logged rates, and ``sensor_gyro_fft``'s peaks where logged; the throttle is
``vehicle_thrust_setpoint`` (or ``actuator_controls_0[3]``), the rotor speed ``esc_status``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hexagcs.autopilots.base import logged_param as param
from hexagcs.autopilots.filtermodel import FilterModel

#: The firmware as the report names it.
FIRMWARE = "PX4"
#: Gyro topics in order of preference: (topic, x/y/z fields, post-filter).
GYRO_TOPICS = (
    ("sensor_gyro", ("x", "y", "z"), False),
    ("vehicle_angular_velocity", ("xyz[0]", "xyz[1]", "xyz[2]"), True),
)
#: The rate its gyro filters are modelled at when the log does not show the sensor's (Hz).
SENSOR_RATE_HZ = 1000.0
#: Its defaults for what a log may lack: IMU_GYRO_CUTOFF, IMU_DGYRO_CUTOFF,
#: IMU_GYRO_RATEMAX, IMU_GYRO_NFx_BW.
GYRO_CUTOFF_HZ, DGYRO_CUTOFF_HZ, RATEMAX_HZ, NOTCH_BW_HZ = 40.0, 30.0, 400.0, 20.0


def read(path: Path) -> Any:
    """The gyro batches, throttle, rotor speed and FFT peaks of a ULog (see the module
    docstring), the warnings on their rate not yet added."""
    from hexagcs.filters.logdata import GyroLog, chunks
    from hexagcs.logfiles import ulog

    names = tuple(t for t, _, _ in GYRO_TOPICS) + (
        "sensor_gyro_fft", "vehicle_thrust_setpoint", "actuator_controls_0", "esc_status")  # fmt: skip
    log = ulog.load(path, names)
    tp, params = log.topics, dict(log.params)
    batches, source = [], ""
    for name, cols, post in GYRO_TOPICS:
        top = tp.get(name)
        if top is not None and all(c in top.fields for c in cols):
            xyz = np.stack([np.asarray(top[c], dtype=float) for c in cols], 1)
            batches = chunks(top.t, xyz, post)
            if batches:
                source = name
                break
    thr = None
    if (ts := tp.get("vehicle_thrust_setpoint")) is not None and "xyz[2]" in ts.fields:
        thr = (ts.t, -np.asarray(ts["xyz[2]"], dtype=float))
    elif (ac := tp.get("actuator_controls_0")) is not None and "control[3]" in ac.fields:
        thr = (ac.t, np.asarray(ac["control[3]"], dtype=float))
    rotor = None
    if (es := tp.get("esc_status")) is not None:
        cols = [c for c in es.fields if c.startswith("esc[") and c.endswith("].esc_rpm")]
        if cols:
            rpm = np.nanmean(np.stack([np.asarray(es[c], dtype=float) for c in cols]), 0)
            if np.nanmax(rpm, initial=0) > 0:
                rotor = (es.t, rpm / 60.0)
    fft = None
    if (ff := tp.get("sensor_gyro_fft")) is not None and "peak_frequencies_x[0]" in ff.fields:
        fft = (ff.t, np.asarray(ff["peak_frequencies_x[0]"], dtype=float))
    return GyroLog(path, FIRMWARE, source, batches, params, thr, rotor, fft,
                   airborne=list(log.airborne))  # fmt: skip


class Px4Filters(FilterModel):
    """PX4's filters (see the module docstring)."""

    name = FIRMWARE
    param_roles = (
        ("IMU_GYRO_NF", "notch"),
        ("IMU_GYRO_CUTOFF", "gyro"),
        ("IMU_DGYRO_CUTOFF", "dterm"),
    )
    sensor_rate_sources = ("sensor_gyro",)
    error_filter = False
    dterm_at_gyro_rate = True
    dterm_filter = False  # IMU_DGYRO_CUTOFF is every axis's: the joint design keeps it

    def read_gyro(self, path: Path) -> Any:
        return read(Path(path))

    def from_params(self, params: Mapping[str, float], gyro_rate_hz: float, axis: str) -> Any:
        """Missing parameters take PX4's defaults (IMU_GYRO_CUTOFF 40 Hz, IMU_DGYRO_CUTOFF
        30 Hz) and are named in ``notes``; ``gyro_rate_hz`` is the sensor rate."""
        from hexagcs.filters.filterset import FilterSet

        notes = [
            f"{name} not in the log: PX4's default taken"
            for name in ("IMU_GYRO_CUTOFF", "IMU_DGYRO_CUTOFF")
            if name not in params
        ]
        static = []
        for i in (0, 1):
            c = param(params, f"IMU_GYRO_NF{i}_FRQ", 0.0)
            bw = param(params, f"IMU_GYRO_NF{i}_BW", NOTCH_BW_HZ)
            if c > 0:
                static.append((c, bw))
        return FilterSet(
            model=self, gyro_rate_hz=gyro_rate_hz,
            loop_rate_hz=param(params, "IMU_GYRO_RATEMAX", RATEMAX_HZ),
            gyro_lpf_hz=param(params, "IMU_GYRO_CUTOFF", GYRO_CUTOFF_HZ),
            static_notches=tuple(static),
            dterm_lpf_hz=param(params, "IMU_DGYRO_CUTOFF", DGYRO_CUTOFF_HZ), axis=axis,
            notes=tuple(notes),
        )  # fmt: skip

    def params(self, fset: Any) -> dict[str, float]:
        out = {"IMU_GYRO_CUTOFF": fset.gyro_lpf_hz, "IMU_DGYRO_CUTOFF": fset.dterm_lpf_hz}
        for i, (c, bw) in enumerate(fset.static_notches[:2]):
            out[f"IMU_GYRO_NF{i}_FRQ"] = c
            out[f"IMU_GYRO_NF{i}_BW"] = bw
        return out

    def notch_params(self, notch: Any) -> dict[str, float]:
        # a static notch on the fundamental: PX4's notches follow no throttle
        return {"IMU_GYRO_NF0_FRQ": notch.freq_hz, "IMU_GYRO_NF0_BW": notch.bandwidth_hz}

    def with_notch(self, fset: Any, notch: Any) -> Any:
        # the designed notch becomes the first static notch, in place of both of its own
        if notch is None:
            return fset
        return replace(fset, static_notches=((notch.freq_hz, notch.bandwidth_hz),))

    def filter_rate(self, params: Mapping[str, float], source: str, fs_log: float) -> float:
        """The log's rate where it logs ``sensor_gyro``, else :data:`SENSOR_RATE_HZ`."""
        return fs_log if source in self.sensor_rate_sources else SENSOR_RATE_HZ

    def filter_rate_note(self, source: str) -> str:
        if source in self.sensor_rate_sources:
            return ""
        return "the gyro filters are modelled at 1 kHz (the sensor rate is not logged)"

    def fast_data_warning(self, found: str) -> str:
        return (f"{found}: log the gyro at its sensor rate: set SDLOG_PROFILE bit 3 (high rate) "
                "or bit 4 (debug), or bit 7 (raw FIFO: sensor_gyro_fifo) and fly again")  # fmt: skip

    def no_pre_filter(self) -> str:
        return "the log has no pre-filter gyro (sensor_gyro)"
