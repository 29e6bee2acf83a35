"""Cut identification datasets out of a campaign's onboard log.

For each manoeuvre: the rate controller's output on its axis (the model input u: hexa-sitl's
virtual control in %, ArduCopter's normalised RATE.ROut/POut/YOut), the measured rate (the
model output y, rad/s), plus angle, reference, excitation and a simulator's true rate,
resampled to the mission's rate, and ``recorded``: 1 where a sample stands on a log
record, 0 where the log dropped records and the sample was interpolated across the hole.
Where the autopilot logs each is its profile's :class:`LogSignals`; the log is read by
:func:`hexagcs.logfiles.load`, DataFlash or ULog alike, and cut from its table view
(:meth:`~hexagcs.logfiles.FlightLog.tables`: ``{topic: {field: values, "TimeUS": µs}}``,
which the functions here take as ``log``). Per axis, the first
estimation and the first validation manoeuvre are also written as ``<axis>_est`` and
``<axis>_val``, the layout ``hexagcs ident`` reads.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
from scipy import signal as sps

from hexagcs import logfiles
from hexagcs.autopilots.base import LogSignals
from hexagcs.campaigns.mission import Manoeuvre, Mission
from hexagcs.errors import FileFormatError
from sitl.fileio import atomic_write_bytes, atomic_write_text

COLUMNS = ("t", "u", "y", "angle", "ref", "exc", "y_true", "recorded")
UNITS = {
    "t": "s",
    "u": "%",
    "y": "rad/s",
    "angle": "rad",
    "ref": "rad|rad/s",
    "exc": "SI",
    "y_true": "rad/s",
    "recorded": "0|1",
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


#: A pause in the excitation records longer than this (µs) separates two runs.
RUN_GAP_US = 100_000


def excitation_runs(log: dict, signals: LogSignals) -> list[tuple[int | None, int, int]]:
    """(axis code, first µs, last µs) of every stretch the onboard excitation ran.

    Without an axis field (ArduCopter's SIDD) the axis is None and a stretch is a run of
    records whose excitation is non-zero somewhere, cut where the records pause. Empty
    for an autopilot that logs no excitation (``signals.excitation`` None: PX4).
    """
    if signals.excitation is None or signals.excitation[0] not in log:
        return []
    msg, value = signals.excitation
    t = np.asarray(log[msg]["TimeUS"], dtype=np.int64)
    if signals.excitation_axis is None:
        exc = np.asarray(log[msg][value], dtype=float)
        cuts = np.flatnonzero(np.diff(t) > RUN_GAP_US) + 1
        out: list[tuple[int | None, int, int]] = []
        for idx in np.split(np.arange(len(t)), cuts):
            live = idx[exc[idx] != 0.0]
            if len(live):
                out.append((None, int(t[live[0]]), int(t[live[-1]])))
        return out
    axis = np.asarray(log[msg][signals.excitation_axis], dtype=int)
    runs = []
    on = np.flatnonzero(np.diff(np.concatenate([[0], (axis > 0).astype(int), [0]])))
    for a, b in zip(on[::2], on[1::2], strict=True):
        runs.append((int(axis[a]), int(t[a]), int(t[b - 1])))
    return runs


def refine_windows(windows: Sequence[Window], log: dict, signals: LogSignals) -> list[Window]:
    """Snap onboard-flown windows to the exact stretches the log's excitation records
    (SIDD) show, of the manoeuvre's axis code (``signals.sid_axes``) where the log names
    it; windows of a log without them stay as they are."""
    runs = excitation_runs(log, signals)
    out = []
    for w in windows:
        best = None
        code = signals.sid_axes.get((w.manoeuvre.axis, w.manoeuvre.input))
        for axis, a, b in runs:
            if axis is not None and axis != code:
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


def cut(log: dict, window: Window, rate_hz: float, signals: LogSignals) -> dict[str, np.ndarray]:
    """One manoeuvre's dataset (columns of :data:`COLUMNS`), SI units (u in the
    autopilot's output unit, ``signals.u_unit``)."""
    m = window.manoeuvre
    u_msg, u_field = _need(signals.u, m.axis, "controller output")
    t_us = np.asarray(_field(log, u_msg, "TimeUS"), dtype=np.int64)
    sel = (t_us >= window.start_us) & (t_us <= window.end_us)
    if np.count_nonzero(sel) < 10:
        raise FileFormatError(f"manoeuvre {m.name}: fewer than 10 log records in its window")
    fs_in = log_rate_hz(log, window, signals)
    times = t_us[sel]
    records = times
    u = _field(log, u_msg, u_field)[sel]
    if np.max(np.diff(times)) > 1.5e6 / fs_in:
        # The log dropped records (ArduPilot drops what its full buffer cannot take): the
        # records left are not evenly spaced, so they are put on the loop's time grid
        # first; resampled as they are, the dataset's time would shrink by what is missing.
        n_grid = int(round((times[-1] - times[0]) * 1e-6 * fs_in)) + 1
        grid = times[0] + np.arange(n_grid) * (1e6 / fs_in)
        u = np.interp(grid, times, u)
        times = grid

    def col(where, scale=1.0):
        if where is not None:
            where = signals.source(where, log)
        if where is None or where[0] not in log or where[1] not in log[where[0]]:
            return np.zeros(len(times))
        msg, name = where
        tm = np.asarray(log[msg]["TimeUS"], dtype=np.int64)
        v = np.asarray(log[msg][name], dtype=float) * scale
        return np.interp(times, tm, v)

    y = col(signals.y.get(m.axis), signals.y_scale)
    angle = col(signals.angle.get(m.axis), signals.angle_scale)
    refs = signals.ref_angle if m.input == "angle" else signals.ref_rate
    ref = col(refs.get(m.axis), signals.angle_scale)
    exc = col(signals.excitation, signals.exc_scale.get(m.input, 1.0))
    y_true = col(signals.truth.get(m.axis))
    data = {"u": u, "y": y, "angle": angle, "ref": ref, "exc": exc, "y_true": y_true}
    data = {k: _resample(v, fs_in, rate_hz) for k, v in data.items()}
    n = len(data["u"])
    t = np.arange(n) / rate_hz
    return {"t": t, **data, "recorded": recorded_mask(t, records, fs_in)}


def recorded_mask(t: np.ndarray, records_us: np.ndarray, fs_in: float) -> np.ndarray:
    """1.0 where a dataset sample (``t`` in s from the first record) stands on log records
    of the controller output, 0.0 where it was interpolated across records the log dropped.

    Values in a dropped stretch are a straight line, not what was flown: a verification
    judges rise and overshoot only where records are. On a dataset resampled from the loop
    rate ``fs_in``, a sample counts as recorded when every loop period within half a
    dataset period of it has its record.
    """
    rel = (np.asarray(records_us, dtype=np.int64) - int(records_us[0])) * 1e-6
    slots = np.rint(rel * fs_in).astype(int)  # each record's loop period
    n_loop = int(slots[-1]) + 1
    have = np.zeros(n_loop, dtype=bool)
    have[slots] = True
    if len(t) < 2:
        return np.ones(len(t))
    half = 0.5 * float(t[1] - t[0])
    lo = np.clip(np.ceil((t - half) * fs_in - 1e-9).astype(int), 0, n_loop - 1)
    hi = np.clip(np.floor((t + half) * fs_in + 1e-9).astype(int), 0, n_loop - 1)
    missing = np.concatenate([[0], np.cumsum(~have)])
    none_missing = missing[np.maximum(hi, lo) + 1] - missing[lo] == 0
    return none_missing.astype(float)


def longest_unrecorded_s(recorded: np.ndarray, dt: float) -> float:
    """Longest stretch (s) of consecutive samples with no log record under them."""
    missing = np.concatenate([[0], (np.asarray(recorded) < 0.5).astype(int), [0]])
    edges = np.flatnonzero(np.diff(missing))
    runs = edges[1::2] - edges[::2]
    return float(runs.max() * dt) if runs.size else 0.0


def _need(table: dict, axis: str, what: str) -> tuple[str, str]:
    try:
        return table[axis]
    except KeyError:
        raise FileFormatError(f"this autopilot's log has no {axis} {what}") from None


def log_rate_hz(log: dict, window: Window, signals: LogSignals) -> float:
    """Rate of the controller-output records in ``window``: the rate the loop held u at."""
    msg, _ = _need(signals.u, window.manoeuvre.axis, "controller output")
    t_us = np.asarray(log[msg]["TimeUS"], dtype=np.int64)
    t = t_us[(t_us >= window.start_us) & (t_us <= window.end_us)]
    return round(1e6 / float(np.median(np.diff(t))), 6)


#: Lowest frequency (Hz) of the logged rate's noise spectrum a dataset keeps: above the
#: rate loop's reach, where the rate the log holds at the loop's rate is the gyro's noise
#: through its filter.
NOISE_FROM_HZ = 50.0


def rate_noise_spectrum(
    y: np.ndarray, fs: float, from_hz: float = NOISE_FROM_HZ
) -> tuple[np.ndarray, np.ndarray]:
    """The one-sided power spectrum ((rad/s)²/Hz, Welch) of a rate ``y`` logged at ``fs``
    from ``from_hz`` to 0.45 ``fs``: (frequencies, densities), empty for a record too
    short or too slow to reach ``from_hz``."""
    y = np.asarray(y, dtype=float)
    if not (0.45 * fs > from_hz) or y.size < 64 or not np.all(np.isfinite(y)):
        return np.zeros(0), np.zeros(0)
    f, p = sps.welch(y - y.mean(), fs=fs, nperseg=min(y.size, 128))
    sel = (f >= from_hz) & (f <= 0.45 * fs)
    return f[sel], p[sel]


def window_noise(log: dict, window: Window, signals: LogSignals) -> dict[str, np.ndarray]:
    """The noise spectrum (:func:`rate_noise_spectrum`) of the rate the log holds over
    ``window`` at its own rate, as ``noise_f`` and ``noise_psd``: the datasets are
    resampled to the mission's rate, below the band where the noise alone moves the rate.
    Empty where the log has no rate for the axis."""
    where = signals.y.get(window.manoeuvre.axis)
    if where is not None:
        where = signals.source(where, log)
    if where is None or where[0] not in log or where[1] not in log[where[0]]:
        return {}
    t_us = np.asarray(log[where[0]]["TimeUS"], dtype=np.int64)
    sel = (t_us >= window.start_us) & (t_us <= window.end_us)
    if np.count_nonzero(sel) < 64:
        return {}
    fs = 1e6 / float(np.median(np.diff(t_us[sel])))
    y = np.asarray(log[where[0]][where[1]], dtype=float)[sel] * signals.y_scale
    f, p = rate_noise_spectrum(y, fs)
    return {"noise_f": f, "noise_psd": p} if f.size else {}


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


def write_dataset(
    path_stem: Path, data: dict[str, np.ndarray], meta: dict, extra: dict | None = None
) -> None:
    """``<stem>.npz`` and ``<stem>.csv``, each written atomically; ``extra``: arrays of
    other lengths than the columns (the rate's noise spectrum), in the ``.npz`` only."""
    import io

    buf = io.BytesIO()
    more = {k: np.asarray(v, dtype=float) for k, v in (extra or {}).items()}
    np.savez(buf, **data, **{k: np.asarray(v) for k, v in meta.items()}, **more)
    atomic_write_bytes(path_stem.with_suffix(".npz"), buf.getvalue())
    header = ",".join(COLUMNS)
    unit = {**UNITS, "u": str(meta.get("u_unit", UNITS["u"]))}
    units = "# units: " + ", ".join(f"{c} [{unit[c]}]" for c in COLUMNS)
    meta_line = "# " + ", ".join(f"{k}={v}" for k, v in meta.items())
    rows = np.column_stack([data[c] for c in COLUMNS])
    sio = io.StringIO()
    np.savetxt(sio, rows, delimiter=",", fmt="%.9g")
    atomic_write_text(
        path_stem.with_suffix(".csv"), f"{units}\n{meta_line}\n{header}\n{sio.getvalue()}"
    )


@dataclass(frozen=True)
class CutDataset:
    """One manoeuvre's dataset cut from a log, not yet written: its columns, the metadata
    and extra arrays of its files, and the summary the manifest keeps of it."""

    manoeuvre: Manoeuvre
    data: dict[str, np.ndarray]
    meta: dict
    extra: dict[str, np.ndarray]
    summary: dict


def cut_datasets(
    log_path: Path,
    windows: Sequence[Window],
    mission: Mission,
    out_max: float,
    signals: LogSignals,
) -> list[CutDataset]:
    """Cut every manoeuvre's dataset out of one log (see :func:`write_datasets`).

    Each summary also says which share of the dataset's samples stand on log records
    (``recorded``, the mean of :func:`recorded_mask`) and the longest stretch without
    (``longest_unrecorded_s``).
    """
    try:
        log = logfiles.load(log_path, signals.messages()).tables(signals.messages())
    except Exception as exc:  # a broken file raises many kinds
        raise FileFormatError(f"{log_path}: cannot read the log ({exc})") from None
    u_msgs = {msg for msg, _ in signals.u.values()}
    if not u_msgs & set(log):
        raise FileFormatError(
            f"{log_path}: no {'/'.join(sorted(u_msgs))} records (not this autopilot's log?)"
        )
    windows = refine_windows(windows, log, signals)
    logged = log
    log, clipped, mixer = with_delivered_controls(log, signals)
    cuts = []
    for w in windows:
        m = w.manoeuvre
        data = cut(log, w, mission.rate_hz, signals)
        u_msg, u_field = _need(signals.u, m.axis, "controller output")
        t_us = np.asarray(log[u_msg]["TimeUS"], dtype=np.int64)
        in_window = (t_us >= w.start_us) & (t_us <= w.end_us)
        if clipped is not None and clipped[in_window].any():
            # both inputs go to identification, which keeps the one that validates better
            data["u_logged"] = cut(logged, w, mission.rate_hz, signals)["u"]
        u_loop = _field(logged, u_msg, u_field)[in_window]
        saturated = round(saturated_fraction(u_loop, out_max), 4)
        at_limit = round(float(np.mean(clipped[in_window])), 4) if clipped is not None else None
        meta = {
            "axis": m.axis,
            "use": m.use,
            "input": m.input,
            "signal": m.signal,
            "manoeuvre": m.name,
            "rate_hz": mission.rate_hz,
            "filter_hz": m.filter_hz if m.filter_hz is not None else 0.0,
            # u was held at the loop rate: identification corrects for a slower dataset rate
            "hold_hz": log_rate_hz(log, w, signals),
            "saturated": saturated,
            "u_unit": signals.u_unit,
            # u: what the motors delivered where a motor clipped (u_logged: as logged)
            "u_source": "delivered" if "u_logged" in data else "logged",
        }
        dt = 1.0 / mission.rate_hz
        summary = {
            "manoeuvre": m.name,
            "axis": m.axis,
            "use": m.use,
            "samples": int(len(data["t"])),
            "start_us": w.start_us,
            "end_us": w.end_us,
            "saturated": saturated,
            "recorded": round(float(np.mean(data["recorded"])), 4),
            "longest_unrecorded_s": round(longest_unrecorded_s(data["recorded"], dt), 4),
            **({} if at_limit is None else {"motors_at_limit": at_limit}),
        }
        cuts.append(CutDataset(m, data, meta, window_noise(logged, w, signals), summary))
    return cuts


def write_cut_datasets(
    cuts: Sequence[CutDataset], out_dir: Path, short: Collection[str] | None = None
) -> list[dict]:
    """Write datasets cut by :func:`cut_datasets` to ``out_dir``; returns their summaries.

    ``short``: the manoeuvres also written as ``<axis>_est`` / ``<axis>_val``; by default
    the first estimation and the first validation manoeuvre of each axis in ``cuts``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    first_of: dict[tuple[str, str], str] = {}
    for c in cuts:
        first_of.setdefault((c.manoeuvre.axis, c.manoeuvre.use), c.manoeuvre.name)
    if short is None:
        short = set(first_of.values())
    for c in cuts:
        m = c.manoeuvre
        write_dataset(out_dir / m.name, c.data, c.meta, c.extra)
        if m.name in short:
            alias = "est" if m.use == "estimation" else "val"
            write_dataset(out_dir / f"{m.axis}_{alias}", c.data, c.meta, c.extra)
    return [c.summary for c in cuts]


def write_datasets(
    log_path: Path,
    windows: Sequence[Window],
    mission: Mission,
    out_dir: Path,
    out_max: float,
    signals: LogSignals,
) -> list[dict]:
    """Cut and write every manoeuvre's dataset; returns one summary dict per file.

    ``log_path`` is a DataFlash (.bin) or ULog (.ulg) file, told apart by its content.
    ``out_max`` is the vehicle's controller-output limit (hexa-sitl's ATC_OUT_MAX in %,
    1 for ArduCopter's and PX4's normalised output): each summary says which share of the
    window's log records sat at it (``saturated``) and which share of its samples stand
    on log records (``recorded``). ``signals`` is the profile's :class:`LogSignals`:
    where the autopilot logs what.
    """
    cuts = cut_datasets(log_path, windows, mission, out_max, signals)
    return write_cut_datasets(cuts, out_dir)


def campaign_datasets(
    flights: Sequence[tuple[int, Path, Sequence[dict]]],
    mission: Mission,
    out_dir: Path,
    out_max: float,
    signals: LogSignals,
) -> tuple[list[dict], dict[str, dict]]:
    """Cut every flight's datasets and write, of each manoeuvre, the flight whose log kept
    most of its records (:func:`hexagcs.campaigns.reflights.keep_best`).

    ``flights``: (flight number, log, the manifest's windows of that flight) of each flight
    with a log, in flight order. The short names (``<axis>_est``, ``<axis>_val``) go to
    the first estimation and validation manoeuvre of each axis in the mission's order.
    Returns the written datasets' summaries (in the mission's order, each with the
    ``flight`` kept) and the manifest's ``records``: per estimation and validation
    manoeuvre, each flight's recorded share and the flight kept.
    """
    from hexagcs.campaigns import reflights

    by_name = {x.name: x for x in mission.manoeuvres}
    cuts: list[tuple[int, CutDataset]] = []
    for number, log, windows in flights:
        wins = [
            Window(by_name[w["manoeuvre"]], w["start_us"], w["end_us"])
            for w in windows
            if w["manoeuvre"] in by_name
        ]
        if wins:
            cuts += [(number, c) for c in cut_datasets(log, wins, mission, out_max, signals)]
    kept = reflights.keep_best([(n, c.manoeuvre.name, c.summary["recorded"]) for n, c in cuts])
    order = list(by_name)
    chosen = sorted(
        ((n, c) for n, c in cuts if kept.kept_flight(c.manoeuvre.name) == n),
        key=lambda nc: order.index(nc[1].manoeuvre.name),
    )
    first: dict[tuple[str, str], str] = {}
    for _, c in chosen:
        first.setdefault((c.manoeuvre.axis, c.manoeuvre.use), c.manoeuvre.name)
    summaries = write_cut_datasets([c for _, c in chosen], out_dir, set(first.values()))
    summaries = [{**d, "flight": n} for (n, _), d in zip(chosen, summaries, strict=True)]
    records = {k: v for k, v in kept.record().items() if by_name[k].use in reflights.USES}
    return summaries, records


def with_delivered_controls(log: dict, signals: LogSignals):
    """``log`` with the controller outputs replaced by what the motors delivered.

    Where ``signals.motors`` names the motor outputs and a linear mixer explains them
    (:func:`hexagcs.campaigns.actuators.fit_mixer`), the records in which a motor sat at a
    limit get the controls its outputs actually made; the model then describes the
    vehicle's dynamics, not the mixer's clipping. Returns the log (a shallow copy when
    changed), the per-record clipped mask of the controls' message (None when unchanged)
    and the mixer fit (None when unchanged: no motor records, or a mixer that is not
    linear, as ArduCopter's thrust curve makes it).
    """
    from hexagcs.campaigns import actuators

    if signals.motors is None:
        return log, None, None
    msgs = {msg for msg, _ in signals.u.values()}
    mot_msg, mot_fields = signals.motors
    if len(msgs) != 1 or mot_msg not in log:
        return log, None, None
    (u_msg,) = msgs
    names = [f for _, f in signals.u.values()]
    fields = [f for f in mot_fields if f in log[mot_msg]]
    if u_msg not in log or not fields or not all(f in log[u_msg] for f in names):
        return log, None, None
    t = np.asarray(log[u_msg]["TimeUS"], dtype=float)
    tm = np.asarray(log[mot_msg]["TimeUS"], dtype=float)
    if t.size < 2 or tm.size < 2:
        return log, None, None
    controls = np.column_stack([np.asarray(log[u_msg][f], dtype=float) for f in names])
    outputs = np.column_stack([np.interp(t, tm, np.asarray(log[mot_msg][f], dtype=float))
                               for f in fields])  # fmt: skip
    low, high = signals.motor_limits
    mixer = actuators.fit_mixer(controls, outputs, low, high)
    if mixer is None or not mixer.linear:
        return log, None, None
    delivered, clipped = actuators.delivered_controls(mixer, controls, outputs, low, high)
    changed = dict(log)
    changed[u_msg] = dict(log[u_msg])
    for k, f in enumerate(names):
        changed[u_msg][f] = delivered[:, k]
    return changed, clipped, mixer
