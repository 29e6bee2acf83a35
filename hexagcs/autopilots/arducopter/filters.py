"""ArduCopter's gyro and rate-PID filters as ``hexagcs filters`` models them.

* at the gyro rate (the IMU backend's, ``INS_GYRO_RATE``): the gyro low-pass
  ``INS_GYRO_FILTER`` (``LowPassFilter2p``) and the harmonic notches ``INS_HNTCH_*`` and
  ``INS_HNTC2_*`` (``HarmonicNotchFilter``);
* at the loop rate (``SCHED_LOOP_RATE``): AC_PID's first-order error and derivative filters
  ``ATC_RAT_*_FLTE`` (before P, I and D) and ``ATC_RAT_*_FLTD`` (on D).

Its log's gyro is read by :mod:`hexagcs.autopilots.arducopter.gyrolog`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from hexagcs.autopilots.arducopter import gyrolog
from hexagcs.autopilots.base import AXIS_CODES
from hexagcs.autopilots.base import logged_param as param
from hexagcs.autopilots.filtermodel import FilterModel

#: INS_HNTCH_MODE values.
NOTCH_MODES = {0: "fixed", 1: "throttle", 2: "RPM sensor", 3: "ESC telemetry", 4: "in-flight FFT"}
#: The parameter prefixes of its two harmonic notches.
NOTCH_PREFIXES = ("INS_HNTCH_", "INS_HNTC2_")
#: Its defaults for what a log may lack: INS_GYRO_FILTER, SCHED_LOOP_RATE, ATC_RAT_*_FLTD.
GYRO_FILTER_HZ, LOOP_RATE_HZ, FLTD_HZ = 20.0, 400.0, 20.0


class ArduPilotFilters(FilterModel):
    """ArduCopter's filters (see the module docstring)."""

    name = gyrolog.FIRMWARE
    param_roles = (
        ("INS_HNTCH_", "notch"),
        ("INS_HNTC2_", "notch"),
        ("INS_GYRO_FILTER", "gyro"),
        ("_FLTD", "dterm"),
        ("_FLTE", "error"),
    )
    sensor_rate_sources = gyrolog.SENSOR_RATE_SOURCES
    error_filter = True
    dterm_at_gyro_rate = False
    learned_hover_param = "MOT_THST_HOVER"

    def read_gyro(self, path: Path) -> Any:
        return gyrolog.read(Path(path))

    def from_params(self, params: Mapping[str, float], gyro_rate_hz: float, axis: str) -> Any:
        """Missing parameters take ArduCopter's defaults (INS_GYRO_FILTER 20 Hz, a 400 Hz
        loop, FLTD 20 Hz) and are named in ``notes``; ``gyro_rate_hz`` is the backend rate
        (the one the batch sampler reports)."""
        from hexagcs.filters.filterset import FilterSet, HarmonicNotch

        ax = AXIS_CODES[axis]
        notes = [
            f"{name} not in the log: ArduCopter's default taken"
            for name in ("INS_GYRO_FILTER", "SCHED_LOOP_RATE", f"ATC_RAT_{ax}_FLTD")
            if name not in params
        ]
        notches = []
        for prefix in NOTCH_PREFIXES:
            if param(params, f"{prefix}ENABLE", 0.0) <= 0:
                continue
            mode = int(param(params, f"{prefix}MODE", 1))
            if mode not in (0, 1):
                notes.append(f"{prefix}MODE {mode} ({NOTCH_MODES.get(mode, '?')}): the notch is "
                             f"held at {prefix}FREQ, hexagcs does not follow that source")  # fmt: skip
            notches.append(HarmonicNotch(
                freq_hz=param(params, f"{prefix}FREQ", 80.0),
                bandwidth_hz=param(params, f"{prefix}BW", 40.0),
                attenuation_db=param(params, f"{prefix}ATT", 40.0),
                harmonics=int(param(params, f"{prefix}HMNCS", 3)),
                ref=param(params, f"{prefix}REF", 0.0), mode=mode,
                min_ratio=param(params, f"{prefix}FM_RAT", 1.0),
                options=int(param(params, f"{prefix}OPTS", 0)),
            ))  # fmt: skip
        return FilterSet(
            model=self, gyro_rate_hz=gyro_rate_hz,
            loop_rate_hz=param(params, "SCHED_LOOP_RATE", LOOP_RATE_HZ),
            gyro_lpf_hz=param(params, "INS_GYRO_FILTER", GYRO_FILTER_HZ), notches=tuple(notches),
            error_lpf_hz=param(params, f"ATC_RAT_{ax}_FLTE", 0.0),
            dterm_lpf_hz=param(params, f"ATC_RAT_{ax}_FLTD", FLTD_HZ), axis=axis,
            notes=tuple(notes),
        )  # fmt: skip

    def params(self, fset: Any) -> dict[str, float]:
        ax = AXIS_CODES[fset.axis]
        out = {"INS_GYRO_FILTER": fset.gyro_lpf_hz, f"ATC_RAT_{ax}_FLTE": fset.error_lpf_hz,
               f"ATC_RAT_{ax}_FLTD": fset.dterm_lpf_hz}  # fmt: skip
        for n, prefix in zip(fset.notches, NOTCH_PREFIXES, strict=False):
            out |= self.notch_params(n, prefix)
        return out

    def notch_params(self, notch: Any, prefix: str = NOTCH_PREFIXES[0]) -> dict[str, float]:
        return {f"{prefix}ENABLE": 1, f"{prefix}MODE": notch.mode, f"{prefix}FREQ": notch.freq_hz,
                f"{prefix}BW": notch.bandwidth_hz, f"{prefix}ATT": notch.attenuation_db,
                f"{prefix}HMNCS": notch.harmonics, f"{prefix}REF": notch.ref,
                f"{prefix}FM_RAT": notch.min_ratio, f"{prefix}OPTS": notch.options}  # fmt: skip

    def with_notch(self, fset: Any, notch: Any) -> Any:
        # the first harmonic notch is the designed one; without one, none is left
        return replace(fset, notches=(notch,) if notch else ())

    def filter_rate(self, params: Mapping[str, float], source: str, fs_log: float) -> float:
        """The log's rate where it logs the gyro at the sensor rate, else the backend rate
        ``INS_GYRO_RATE`` (1, 2, 4 or 8 kHz)."""
        if source in self.sensor_rate_sources:
            return fs_log
        return 1000.0 * 2 ** int(params.get("INS_GYRO_RATE", 0))

    def fast_data_warning(self, found: str) -> str:
        return (f"{found}: log the batch sampler: set INS_LOG_BAT_MASK 1 (first IMU), "
                "INS_LOG_BAT_OPT 4 (pre- and post-filter; 0 pre-filter only), reboot (it is "
                "allocated at boot) and fly again; or, from 4.5, INS_RAW_LOG_OPT 9 with "
                "LOG_BITMASK bit 19 (IMU_RAW: the primary gyro at its rate, pre- and "
                "post-filter), which a busy logger drops records of")  # fmt: skip

    def dropped_warning(self, dropped: int, source: str) -> str:
        if dropped <= 0 or source == gyrolog.BATCH_SAMPLER:
            return ""  # the sampler posts a refused record again: its batches stay whole
        return (f"the logger dropped {dropped} messages while the gyro was logged (DSF.Dp: its "
                f"buffer was full), which cuts a continuous gyro (GYR) into pieces: log the batch sampler "
                "instead (INS_LOG_BAT_MASK 1, INS_LOG_BAT_OPT 4, then reboot; INS_RAW_LOG_OPT "
                "0 and LOG_BITMASK bit 19 off), whose batches stay whole")  # fmt: skip

    def no_pre_filter(self) -> str:
        return "the log has no pre-filter batches (INS_LOG_BAT_OPT 4 logs both)"

    def notch_throttle(self, params: Mapping[str, float]) -> float | None:
        return params.get("INS_HNTCH_REF") or None

    def enabling_params(
        self, new: Mapping[str, float], current: Mapping[str, float]
    ) -> dict[str, float]:
        # a notch's other parameters stay hidden until its ENABLE is set
        return {
            f"{p}ENABLE": 1.0
            for p in NOTCH_PREFIXES
            if new.get(f"{p}ENABLE", 0.0) > 0 and current.get(f"{p}ENABLE", 0.0) <= 0
        }

    def reboot_params(self, before: Mapping[str, float], new: Mapping[str, float]) -> list[str]:
        # AP_InertialSensor allocates the notches at boot, for the harmonics and options
        # (double notch) set then: a notch switched on or given more filters waits for a reboot
        names = [f"{p}{n}" for p in NOTCH_PREFIXES for n in ("ENABLE", "HMNCS", "OPTS")]
        names.append("INS_GYRO_RATE")
        return [n for n in names if n in new and before.get(n) is not None
                and float(before[n]) != float(new[n])]  # fmt: skip
