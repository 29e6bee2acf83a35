"""Where ArduPilot's DataFlash log keeps the fast gyro, the throttle and the rotor speed,
for ``hexagcs filters`` (:class:`hexagcs.autopilots.arducopter.filters.ArduPilotFilters`).

The batch sampler (ISBH headers, ISBD samples; gyro batches only) is read first: each batch
is ``smp_cnt`` contiguous samples at ``smp_rate``, pre-filter or post-filter as
``INS_LOG_BAT_OPT`` says (bit 1 post-filter; bit 2 both, the post-filter batches then carry
the instance plus the number of gyros, as ArduPilot writes them). Without batches, GYR (raw
IMU logging), IMU and RATE are taken at the rate they were logged. The throttle is CTUN.ThO
(the ``get_throttle_out()`` a throttle notch follows); rotor speed comes from ESC telemetry
(ESC.RPM) or the RPM sensor (RPM.rpm1) where logged. The logger's own count of the messages
it dropped (DSF.Dp, cumulative, once a second) says how many went missing while the gyro
was logged (``GyroLog.dropped``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexagcs.filters.logdata import GyroBatch, GyroLog, chunks

#: The firmware as the report names it.
FIRMWARE = "ArduPilot"
#: INS_LOG_BAT_OPT bits.
BAT_SENSOR_RATE, BAT_POST, BAT_PRE_POST = 1, 2, 4
#: INS_RAW_LOG_OPT bits (raw IMU logging, GYR records).
RAW_POST, RAW_PRE_POST = 4, 8
#: The batch sampler's source name.
BATCH_SAMPLER = "batch sampler (ISBH/ISBD)"
#: Sources logged at the rate the filters run at: nothing folds that the autopilot does not see.
SENSOR_RATE_SOURCES = (BATCH_SAMPLER, "GYR")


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
                             xyz[:count].astype(float) / mul, post, sensor, 1.0 / mul))  # fmt: skip
    return [b for b in out if b.sensor == 0]


def read(path: Path) -> GyroLog:
    """The first gyro's batches of a DataFlash log (see the module docstring), CTUN's
    throttle and the rotor speed, the warnings on their rate not yet added."""
    from hexagcs.logfiles import dataflash

    log = dataflash.read(
        path, types=("ISBH", "ISBD", "GYR", "IMU", "RATE", "CTUN", "ESC", "RPM", "DSF")
    )
    m, params = log.messages, flown_params(log)
    warnings: list[str] = []
    if "ISBH" in m and "ISBD" in m and (batches := _dataflash_batches(m, params)):
        source = BATCH_SAMPLER
    else:
        batches, source = _dataflash_series(log, params)
    thr = None
    if "CTUN" in m and "ThO" in m["CTUN"]:
        c = log.topic("CTUN")
        thr = (c.t, np.asarray(c["ThO"], dtype=float))
    rotor = _dataflash_rotor(log)
    return GyroLog(path, FIRMWARE, source, batches, params, thr, rotor,
                   airborne=list(log.airborne), warnings=warnings,
                   dropped=dropped_between(log, _gyro_span(m)))  # fmt: skip


def _gyro_span(m: dict) -> tuple[float, float] | None:
    """First and last TimeUS (s) of the fast gyro's records (the batch sampler's, raw IMU
    logging's, else IMU's): the time the logger had them to write."""
    for name in ("ISBD", "GYR", "IMU"):
        rec = m.get(name)
        if rec is not None and "TimeUS" in rec and len(rec["TimeUS"]):
            t = np.asarray(rec["TimeUS"], dtype=float) * 1e-6
            return float(t.min()), float(t.max())
    return None


def dropped_between(log, span: tuple[float, float] | None) -> int | None:
    """Messages ArduPilot's logger dropped (its buffer full) from ``span[0]`` to
    ``span[1]`` (s), from its DSF records: ``Dp`` counts since the log began, written once
    a second, so the count is that of the last record in the span (or the first after it)
    less the last before. None without DSF records or a span."""
    rec = log.messages.get("DSF")
    if span is None or rec is None or "Dp" not in rec or "TimeUS" not in rec:
        return None
    t = np.asarray(rec["TimeUS"], dtype=float) * 1e-6
    dp = np.asarray(rec["Dp"], dtype=float)
    if not t.size:
        return None
    before = dp[t < span[0]]
    after = np.flatnonzero(t >= span[1])
    end = dp[after[0]] if after.size else dp[-1]
    return int(end - (before[-1] if before.size else 0.0))


def flown_params(log) -> dict[str, float]:
    """The log's parameters as they were while the fast gyro was logged: a parameter set
    more than once takes the value in effect at the first fast gyro record (GYR or ISBH;
    without them, when the vehicle last left the ground). The log's last value may be one
    put back after landing, as a campaign puts back its logging settings."""
    params = dict(log.params)
    t_ref = None
    for name in ("GYR", "ISBH"):
        rec = log.messages.get(name)
        if rec is not None and "TimeUS" in rec and len(rec["TimeUS"]):
            t = float(np.min(np.asarray(rec["TimeUS"], dtype=float))) * 1e-6
            t_ref = t if t_ref is None else min(t_ref, t)
    if t_ref is None and log.airborne:
        t_ref = log.airborne[-1][0]
    if t_ref is None:
        return params
    for name, history in log.param_history.items():
        before = [v for t, v in history if t <= t_ref]
        if before:
            params[name] = float(before[-1])
    return params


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
            out += chunks(t, xyz, post)
        if out:
            return out, name
    if "RATE" in m and all(c in m["RATE"] for c in ("R", "P", "Y")):
        top = log.topic("RATE")
        xyz = np.radians(np.stack([np.asarray(top[c], dtype=float) for c in ("R", "P", "Y")], 1))
        if out := chunks(top.t, xyz, post=True):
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
