"""Fast gyro samples, throttle and rotor speed from a flight log, for spectra.

ArduPilot DataFlash: the batch sampler (ISBH headers, ISBD samples; gyro batches only) is
read first: each batch is ``smp_cnt`` contiguous samples at ``smp_rate``, pre-filter or
post-filter as ``INS_LOG_BAT_OPT`` says (bit 1 post-filter; bit 2 both, the post-filter
batches then carry the instance plus the number of gyros, as ArduPilot writes them).
Without batches, GYR (raw IMU logging), IMU and RATE are taken at the rate they were logged.
The throttle is CTUN.ThO (the ``get_throttle_out()`` a throttle notch follows); rotor speed
comes from ESC telemetry (ESC.RPM) or the RPM sensor (RPM.rpm1) where logged.

PX4 ULog: ``sensor_gyro`` (pre-filter), then ``vehicle_angular_velocity`` (post-filter) at
their logged rates, and ``sensor_gyro_fft``'s peaks where logged; throttle from
``vehicle_thrust_setpoint`` (or ``actuator_controls_0[3]``), rotor speed from ``esc_status``.

Continuous series are cut into batches of :data:`CHUNK` samples at gaps, so that every
source is a list of :class:`GyroBatch`. A log without fast gyro data gets a warning that
names the parameters to set (:func:`fast_data_warning`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexagcs.logfiles import kind_of
from hexagcs.logfiles.flightlog import LogError

#: Samples per batch a continuous series is cut into (the batch sampler's usual count).
CHUNK = 1024
#: Below this sample rate the gyro says nothing about motor noise: no analysis.
MIN_RATE_HZ = 200.0
#: Below this rate motor harmonics fold over Nyquist: analysed, with a warning.
FAST_RATE_HZ = 1000.0
#: ArduPilot's INS_LOG_BAT_OPT bits.
BAT_SENSOR_RATE, BAT_POST, BAT_PRE_POST = 1, 2, 4
#: Sources logged at the rate the filters run at: nothing folds that the autopilot does not see.
SENSOR_RATE_SOURCES = ("batch sampler (ISBH/ISBD)", "GYR")
#: ArduPilot's INS_RAW_LOG_OPT bits (raw IMU logging, GYR records).
RAW_POST, RAW_PRE_POST = 4, 8


@dataclass(frozen=True)
class GyroBatch:
    """Contiguous gyro samples: start time (s), rate (Hz), ``xyz`` (n x 3, rad/s)."""

    t0: float
    fs: float
    xyz: np.ndarray
    post_filter: bool
    sensor: int = 0

    @property
    def t1(self) -> float:
        return self.t0 + len(self.xyz) / self.fs


@dataclass
class GyroLog:
    """What :func:`read` found: gyro batches, throttle, rotor speed, parameters."""

    path: Path
    autopilot: str
    source: str
    batches: list[GyroBatch]
    params: dict[str, float]
    throttle: tuple[np.ndarray, np.ndarray] | None = None  # (t, 0..1)
    rotor_hz: tuple[np.ndarray, np.ndarray] | None = None  # (t, Hz), mean over motors
    fft_peaks: tuple[np.ndarray, np.ndarray] | None = None  # PX4 (t, Hz) of the first peak
    airborne: list[tuple[float, float]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def pre(self) -> list[GyroBatch]:
        return [b for b in self.batches if not b.post_filter]

    def post(self) -> list[GyroBatch]:
        return [b for b in self.batches if b.post_filter]

    def throttle_of(self, batch: GyroBatch) -> float:
        """Mean throttle over a batch (NaN without throttle)."""
        if self.throttle is None:
            return float("nan")
        t, thr = self.throttle
        tt = np.linspace(batch.t0, batch.t1, 16)
        return float(np.mean(np.interp(tt, t, thr)))

    def rotor_of(self, batch: GyroBatch) -> float:
        """Mean rotor speed (Hz) over a batch (NaN without ESC/RPM data)."""
        if self.rotor_hz is None:
            return float("nan")
        t, hz = self.rotor_hz
        sel = (t >= batch.t0 - 0.1) & (t <= batch.t1 + 0.1)
        return float(np.mean(hz[sel])) if sel.any() else float("nan")


def fast_data_warning(autopilot: str, found: str) -> str:
    """What to set for gyro data fast enough for spectra (one line)."""
    if autopilot == "PX4":
        return (f"{found}: log the gyro at its sensor rate: set SDLOG_PROFILE bit 3 (high rate) "
                "or bit 4 (debug), or bit 7 (raw FIFO: sensor_gyro_fifo) and fly again")  # fmt: skip
    return (f"{found}: log the batch sampler: set INS_LOG_BAT_MASK 1 (first IMU), "
            "INS_LOG_BAT_OPT 4 (pre- and post-filter; 0 pre-filter only), "
            "LOG_BITMASK bit 19 (IMU_RAW) and fly again; or, from 4.5, "
            "INS_RAW_LOG_OPT 9 (primary gyro at its rate, pre- and post-filter)")  # fmt: skip


def read(path: str | os.PathLike) -> GyroLog:
    """The gyro batches of a DataFlash or ULog file (LogError if it is neither)."""
    if kind_of(path) == "ulog":
        return _read_ulog(Path(path))
    return _read_dataflash(Path(path))


def _chunks(t: np.ndarray, xyz: np.ndarray, post: bool, sensor: int = 0) -> list[GyroBatch]:
    """Cut a time series at gaps (> 3 median intervals) into batches of :data:`CHUNK`."""
    if t.size < 64:
        return []
    dt = np.diff(t)
    med = float(np.median(dt))
    if not med > 0:
        return []
    cuts = np.concatenate([[0], np.flatnonzero(dt > 3 * med) + 1, [t.size]])
    out = []
    for s, e in zip(cuts[:-1], cuts[1:], strict=True):
        for k in range(s, e - CHUNK // 4, CHUNK):
            seg = slice(k, min(k + CHUNK, e))
            n = seg.stop - seg.start
            if n >= CHUNK // 4:
                fs = (n - 1) / (t[seg.stop - 1] - t[seg.start]) if n > 1 else 1 / med
                out.append(GyroBatch(float(t[seg.start]), float(fs), xyz[seg], post, sensor))
    # one length for all (one spectral resolution): the full chunks, when there are any
    full = [b for b in out if len(b.xyz) == CHUNK]
    return full or out


def _dataflash_batches(m: dict, params: dict) -> list[GyroBatch]:
    """Gyro batches of the batch sampler (ISBH/ISBD), instance 0 of each kind."""
    h, d = m["ISBH"], m["ISBD"]
    opt = int(params.get("INS_LOG_BAT_OPT", 0))
    n_gyro = sum(1 for k in ("INS_GYR_ID", "INS_GYR2_ID", "INS_GYR3_ID") if params.get(k, 0))
    offset = bool(opt & BAT_PRE_POST) or (bool(opt & BAT_POST) and bool(opt & BAT_SENSOR_RATE))
    order = np.lexsort((d["seqno"], d["N"]))
    dn, dx, dy, dz = d["N"][order], d["x"][order], d["y"][order], d["z"][order]
    out = []
    for i in np.flatnonzero(h["type"] == 1):  # 1: gyro (0: accelerometer)
        rows = np.flatnonzero(dn == h["N"][i])
        count = int(h["smp_cnt"][i])
        if rows.size * 32 < count or h["mul"][i] == 0:
            continue  # a batch cut short (the log ended, or records lost)
        mul = float(h["mul"][i])
        xyz = np.stack([dx[rows].reshape(-1), dy[rows].reshape(-1), dz[rows].reshape(-1)], 1)
        inst = int(h["instance"][i])
        if offset and n_gyro and inst >= n_gyro:
            post, sensor = True, inst - n_gyro
        else:
            post, sensor = bool(opt & BAT_POST) and not bool(opt & BAT_PRE_POST), inst
        out.append(GyroBatch(float(h["SampleUS"][i]) * 1e-6, float(h["smp_rate"][i]),
                             xyz[:count].astype(float) / mul, post, sensor))  # fmt: skip
    return [b for b in out if b.sensor == 0]


def _read_dataflash(path: Path) -> GyroLog:
    from hexagcs.logfiles import dataflash

    log = dataflash.read(path, types=("ISBH", "ISBD", "GYR", "IMU", "RATE", "CTUN", "ESC", "RPM"))
    m, params = log.messages, dict(log.params)
    warnings: list[str] = []
    if "ISBH" in m and "ISBD" in m and (batches := _dataflash_batches(m, params)):
        source = "batch sampler (ISBH/ISBD)"
    else:
        batches, source = _dataflash_series(log, params)
    thr = None
    if "CTUN" in m and "ThO" in m["CTUN"]:
        c = log.topic("CTUN")
        thr = (c.t, np.asarray(c["ThO"], dtype=float))
    rotor = _dataflash_rotor(log)
    out = GyroLog(path, "ArduPilot", source, batches, params, thr, rotor,
                  airborne=list(log.airborne), warnings=warnings)  # fmt: skip
    _rate_warnings(out)
    return out


def _dataflash_series(log, params: dict) -> tuple[list[GyroBatch], str]:
    """Gyro from raw IMU logging (GYR, at the sensor rate), IMU (instance 0) or RATE (the
    rate loop's measured rate, post-filter), in batches; and the source's name.

    GYR is pre-filter unless ``INS_RAW_LOG_OPT`` says otherwise: bit 2 post-filter, bit 3
    both (the post-filter samples under the instance plus the number of gyros).
    """
    m = log.messages
    opt = int(params.get("INS_RAW_LOG_OPT", 0))
    n_gyro = sum(1 for k in ("INS_GYR_ID", "INS_GYR2_ID", "INS_GYR3_ID") if params.get(k, 0))
    cols = ("GyrX", "GyrY", "GyrZ")
    for name in ("GYR", "IMU"):
        if name not in m or not all(c in m[name] for c in cols):
            continue
        top = log.topic(name)
        inst = next((k for k in ("I", "Instance") if k in top.fields), None)
        ids = np.asarray(top[inst]).astype(int) if inst else np.zeros(len(top), int)
        if name == "IMU":
            kinds = [(0, True)]  # IMU records carry the filtered gyro
        elif opt & RAW_PRE_POST and n_gyro:
            kinds = [(0, False), (n_gyro, True)]
        else:
            kinds = [(0, bool(opt & RAW_POST))]
        series = []
        for i, post in kinds:
            sel = top.select(ids == i)
            xyz = np.stack([np.asarray(sel[c], dtype=float) for c in cols], 1)  # rad/s
            t = (
                np.asarray(sel["SampleUS"], dtype=float) * 1e-6
                if "SampleUS" in sel.fields
                else sel.t
            )
            series.append((t, xyz, post))
        if len(series) == 2:
            # pre- and post-filter of the same samples: cut both at the same instants, so
            # that a prediction from one is checked on the very samples of the other
            common = np.intersect1d(series[0][0], series[1][0])
            series = [(common, xyz[np.searchsorted(t, common)], post) for t, xyz, post in series]
        out = []
        for t, xyz, post in series:
            out += _chunks(t, xyz, post)
        if out:
            return out, name
    if "RATE" in m and all(c in m["RATE"] for c in ("R", "P", "Y")):
        top = log.topic("RATE")
        xyz = np.radians(np.stack([np.asarray(top[c], dtype=float) for c in ("R", "P", "Y")], 1))
        if out := _chunks(top.t, xyz, post=True):
            return out, "RATE"
    return [], ""


def _dataflash_rotor(log) -> tuple[np.ndarray, np.ndarray] | None:
    m = log.messages
    if "ESC" in m and "RPM" in m["ESC"]:
        e = log.topic("ESC")
        rpm = np.asarray(e["RPM"], dtype=float)
        if np.nanmax(rpm, initial=0) > 0:
            # ESC records of all motors interleave: a rolling mean over one round of motors
            n = max(1, len(np.unique(e["Instance"]))) if "Instance" in e.fields else 1
            k = np.ones(n) / n
            return e.t, np.convolve(rpm, k, mode="same") / 60.0
    if "RPM" in m and "rpm1" in m["RPM"]:
        r = log.topic("RPM")
        rpm = np.asarray(r["rpm1"], dtype=float)
        if np.nanmax(rpm, initial=0) > 0:
            return r.t, rpm / 60.0
    return None


def _read_ulog(path: Path) -> GyroLog:
    from hexagcs.logfiles import ulog

    names = ("sensor_gyro", "vehicle_angular_velocity", "sensor_gyro_fft",
             "vehicle_thrust_setpoint", "actuator_controls_0", "esc_status")  # fmt: skip
    log = ulog.load(path, names)
    tp, params = log.topics, dict(log.params)
    batches, source = [], ""
    for name, cols, post in (("sensor_gyro", ("x", "y", "z"), False),
                             ("vehicle_angular_velocity", ("xyz[0]", "xyz[1]", "xyz[2]"), True)):  # fmt: skip
        top = tp.get(name)
        if top is not None and all(c in top.fields for c in cols):
            xyz = np.stack([np.asarray(top[c], dtype=float) for c in cols], 1)
            batches = _chunks(top.t, xyz, post)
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
    out = GyroLog(path, "PX4", source, batches, params, thr, rotor, fft,
                  airborne=list(log.airborne))  # fmt: skip
    _rate_warnings(out)
    return out


def _rate_warnings(g: GyroLog) -> None:
    if not g.batches:
        g.warnings.append(fast_data_warning(g.autopilot, "no gyro samples in the log"))
        return
    fs = float(np.median([b.fs for b in g.batches]))
    if fs < MIN_RATE_HZ:
        g.warnings.append(fast_data_warning(
            g.autopilot, f"the gyro is logged at {fs:.0f} Hz only ({g.source}), too slow for motor noise"))  # fmt: skip
        g.batches = []
    elif fs < FAST_RATE_HZ and g.source not in SENSOR_RATE_SOURCES:
        g.warnings.append(fast_data_warning(
            g.autopilot, f"the gyro is logged at {fs:.0f} Hz ({g.source}): noise above "
            f"{fs / 2:.0f} Hz folds back into the spectrum"))  # fmt: skip
    if g.throttle is None:
        g.warnings.append("no throttle in the log: the spectra are not split by throttle")


def require(g: GyroLog) -> GyroLog:
    """``g`` if it has gyro batches to analyse, else LogError with its warnings."""
    if not g.batches:
        raise LogError(f"{g.path.name}: nothing to analyse: " + "; ".join(g.warnings))
    return g
