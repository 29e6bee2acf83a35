"""Cut identification datasets out of a campaign's onboard log.

For each manoeuvre: the virtual control of its axis (the model input u, %), the measured
rate the controller used (the model output y, rad/s), plus angle, reference, excitation
and the simulator's true rate, resampled to the mission's rate. Per axis, the first
estimation and the first validation manoeuvre are also written as ``<axis>_est`` and
``<axis>_val``, the layout ``hexagcs ident`` reads.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
from scipy import signal as sps

from hexagcs.campaigns.mission import Manoeuvre, Mission
from hexagcs.errors import FileFormatError
from hexagcs.logfiles.dataflash import read_messages
from sitl.fileio import atomic_write_bytes, atomic_write_text

AXIS_COLUMNS = {
    # axis: (VCTL field, IMU field, ATT angle field, SIMT rate field)
    "roll": ("Up", "GyrX", "Roll", "P"),
    "pitch": ("Uq", "GyrY", "Pitch", "Q"),
    "yaw": ("Ur", "GyrZ", "Yaw", "R"),
    "thrust": ("Uw", "AccZ", None, None),
}
COLUMNS = ("t", "u", "y", "angle", "ref", "exc", "y_true")
LOG_MESSAGES = ("VCTL", "IMU", "ATT", "RATE", "SIDD", "SIMT", "MODE")
UNITS = {
    "t": "s",
    "u": "%",
    "y": "rad/s",
    "angle": "rad",
    "ref": "rad|rad/s",
    "exc": "SI",
    "y_true": "rad/s",
}


@dataclass(frozen=True)
class Window:
    """Where a manoeuvre ran, in vehicle time (µs since boot)."""

    manoeuvre: Manoeuvre
    start_us: int
    end_us: int


def _field(log: dict, msg: str, name: str) -> np.ndarray:
    try:
        return np.asarray(log[msg][name], dtype=float)
    except KeyError:
        raise FileFormatError(f"log has no {msg}.{name} records") from None


def excitation_runs(log: dict) -> list[tuple[int, int, int]]:
    """(axis code, first µs, last µs) of every stretch the onboard excitation ran."""
    if "SIDD" not in log:
        return []
    axis = np.asarray(log["SIDD"]["Axis"], dtype=int)
    t = np.asarray(log["SIDD"]["TimeUS"], dtype=np.int64)
    runs = []
    on = np.flatnonzero(np.diff(np.concatenate([[0], (axis > 0).astype(int), [0]])))
    for a, b in zip(on[::2], on[1::2], strict=True):
        runs.append((int(axis[a]), int(t[a]), int(t[b - 1])))
    return runs


def refine_windows(windows: Sequence[Window], log: dict) -> list[Window]:
    """Snap onboard-flown windows to the exact stretches the log's SIDD records show."""
    runs = excitation_runs(log)
    out = []
    for w in windows:
        best = None
        for axis, a, b in runs:
            if axis != w.manoeuvre.sid_axis:
                continue
            overlap = min(b, w.end_us) - max(a, w.start_us)
            if overlap > 0 and (best is None or overlap > best[0]):
                best = (overlap, a, b)
        out.append(Window(w.manoeuvre, best[1], best[2]) if best else w)
    return out


def _resample(x: np.ndarray, fs_in: float, fs_out: float) -> np.ndarray:
    if abs(fs_in - fs_out) < 1e-9:
        return x
    ratio = Fraction(fs_out / fs_in).limit_denominator(200)
    return sps.resample_poly(x, ratio.numerator, ratio.denominator, padtype="line")


def cut(log: dict, window: Window, rate_hz: float) -> dict[str, np.ndarray]:
    """One manoeuvre's dataset (columns of :data:`COLUMNS`), SI units."""
    m = window.manoeuvre
    vctl, gyro, att, truth = AXIS_COLUMNS[m.axis]
    t_us = np.asarray(log["VCTL"]["TimeUS"], dtype=np.int64)
    sel = (t_us >= window.start_us) & (t_us <= window.end_us)
    if np.count_nonzero(sel) < 10:
        raise FileFormatError(f"manoeuvre {m.name}: fewer than 10 log records in its window")
    fs_in = log_rate_hz(log, window)

    def col(msg, name, scale=1.0):
        if name is None or msg not in log:
            return np.zeros(np.count_nonzero(sel))
        tm = np.asarray(log[msg]["TimeUS"], dtype=np.int64)
        v = np.asarray(log[msg][name], dtype=float) * scale
        return np.interp(t_us[sel], tm, v)

    deg = np.pi / 180.0
    u = _field(log, "VCTL", vctl)[sel]
    y = col("IMU", gyro)
    angle = col("ATT", att, deg)
    if m.input == "angle":
        ref = col("ATT", "Des" + att, deg)
    else:
        ref = col("RATE", {"roll": "RDes", "pitch": "PDes", "yaw": "YDes"}.get(m.axis), deg)
    exc = col("SIDD", "Targ")
    y_true = col("SIMT", truth)
    data = {"u": u, "y": y, "angle": angle, "ref": ref, "exc": exc, "y_true": y_true}
    data = {k: _resample(v, fs_in, rate_hz) for k, v in data.items()}
    n = len(data["u"])
    return {"t": np.arange(n) / rate_hz, **data}


def log_rate_hz(log: dict, window: Window) -> float:
    """Rate of the virtual-control records in ``window``: the rate the loop held u at."""
    t_us = np.asarray(log["VCTL"]["TimeUS"], dtype=np.int64)
    t = t_us[(t_us >= window.start_us) & (t_us <= window.end_us)]
    return round(1e6 / float(np.median(np.diff(t))), 6)


def saturated_fraction(u: np.ndarray, out_max: float) -> float:
    """Share of samples where the virtual control sat at its limit ±``out_max`` (%).

    A linear model fitted to records that spend long at the limit is biased: the loop
    was not the system the model describes while it was saturated.
    """
    u = np.asarray(u, dtype=float)
    if u.size == 0:
        return 0.0
    return float(np.mean(np.abs(u) >= out_max * (1.0 - 1e-6)))


def saturation_warnings(summaries: Sequence[dict], out_max: float, limit: float) -> list[str]:
    """One line per dataset summary whose ``saturated`` share exceeds ``limit``."""
    return [
        f"{d['manoeuvre']}: the {d['axis']} virtual control sat at its ±{out_max:g} % limit "
        f"for {100 * d['saturated']:.0f} % of the window; linear models fit and validate "
        "poorly on it (lower the amplitude)"
        for d in summaries
        if d.get("saturated", 0.0) > limit
    ]


def write_dataset(path_stem: Path, data: dict[str, np.ndarray], meta: dict) -> None:
    """``<stem>.npz`` and ``<stem>.csv``, each written atomically."""
    import io

    buf = io.BytesIO()
    np.savez(buf, **data, **{k: np.asarray(v) for k, v in meta.items()})
    atomic_write_bytes(path_stem.with_suffix(".npz"), buf.getvalue())
    header = ",".join(COLUMNS)
    units = "# units: " + ", ".join(f"{c} [{UNITS[c]}]" for c in COLUMNS)
    meta_line = "# " + ", ".join(f"{k}={v}" for k, v in meta.items())
    rows = np.column_stack([data[c] for c in COLUMNS])
    sio = io.StringIO()
    np.savetxt(sio, rows, delimiter=",", fmt="%.9g")
    atomic_write_text(
        path_stem.with_suffix(".csv"), f"{units}\n{meta_line}\n{header}\n{sio.getvalue()}"
    )


def write_datasets(
    log_path: Path,
    windows: Sequence[Window],
    mission: Mission,
    out_dir: Path,
    out_max: float = 100.0,
) -> list[dict]:
    """Cut and write every manoeuvre's dataset; returns one summary dict per file.

    ``out_max`` is the vehicle's virtual-control limit (ATC_OUT_MAX, %): each summary
    says which share of the window's log records sat at it (``saturated``).
    """
    try:
        log = read_messages(log_path, LOG_MESSAGES)
    except Exception as exc:  # pymavlink raises many kinds on a broken file
        raise FileFormatError(f"{log_path}: cannot read the log ({exc})") from None
    if "VCTL" not in log:
        raise FileFormatError(f"{log_path}: no VCTL records (not a hexagcs SITL log?)")
    out_dir.mkdir(parents=True, exist_ok=True)
    windows = refine_windows(windows, log)
    written = []
    first_of: dict[tuple[str, str], str] = {}
    t_us = np.asarray(log["VCTL"]["TimeUS"], dtype=np.int64)
    for w in windows:
        m = w.manoeuvre
        data = cut(log, w, mission.rate_hz)
        in_window = (t_us >= w.start_us) & (t_us <= w.end_us)
        u_loop = _field(log, "VCTL", AXIS_COLUMNS[m.axis][0])[in_window]
        saturated = round(saturated_fraction(u_loop, out_max), 4)
        meta = {
            "axis": m.axis,
            "use": m.use,
            "input": m.input,
            "signal": m.signal,
            "manoeuvre": m.name,
            "rate_hz": mission.rate_hz,
            "filter_hz": m.filter_hz if m.filter_hz is not None else 0.0,
            # u was held at the loop rate: identification corrects for a slower dataset rate
            "hold_hz": log_rate_hz(log, w),
            "saturated": saturated,
        }
        write_dataset(out_dir / m.name, data, meta)
        key = (m.axis, m.use)
        if key not in first_of:
            first_of[key] = m.name
            short = "est" if m.use == "estimation" else "val"
            write_dataset(out_dir / f"{m.axis}_{short}", data, meta)
        written.append(
            {
                "manoeuvre": m.name,
                "axis": m.axis,
                "use": m.use,
                "samples": int(len(data["t"])),
                "start_us": w.start_us,
                "end_us": w.end_us,
                "saturated": saturated,
            }
        )
    return written
