"""Where in a log the vehicle was excited: the segments identification may use.

Segments come, in this order of preference, from

1. the autopilot's own excitation: ArduPilot's SYSTEMID mode (trimmed to its SIDD records,
   the excited axis from SIDS.Ax) and AUTOTUNE mode; PX4's autotune
   (``autotune_attitude_control_status``: each stretch of one state whose rate set-point
   moves, the axis the one it moves most);
2. otherwise the airborne stretches, cut into pieces of :data:`CHUNK_S` seconds and ranked
   by the power of the model input in them.

Every segment lies where the vehicle was armed and flying (the log's ARM/EV events or
PX4's vehicle_status/vehicle_land_detected): never on the ground or disarmed.
:func:`plan` takes estimation and validation data from two segments where there are
several, and leaves a single segment to be split.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexagcs.logfiles.flightlog import FlightLog, LogError, intersect
from hexagcs.logfiles.signals import SignalChoice, si_values

#: Length of the airborne pieces ranked by input power (s).
CHUNK_S = 20.0
#: Shortest segment worth identifying from (s).
MIN_SEGMENT_S = 3.0
#: SID_AXIS codes of ArduCopter's SYSTEMID → axis.
SID_AXES = {1: "roll", 4: "roll", 7: "roll", 10: "roll", 2: "pitch", 5: "pitch", 8: "pitch",
            11: "pitch", 3: "yaw", 6: "yaw", 9: "yaw", 12: "yaw", 13: "thrust"}  # fmt: skip
_PX4_AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class Segment:
    """A stretch of the log (s since boot), what excited it and how strongly.

    ``axis`` is None where the log does not say (AUTOTUNE, airborne stretches); ``power``
    is the variance of the model input in the segment (SI units squared), 0 until scored.
    """

    t0: float
    t1: float
    kind: str
    axis: str | None = None
    power: float = 0.0
    note: str = ""

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def describe(self) -> str:
        axis = f", {self.axis}" if self.axis else ""
        return f"{self.kind} {self.t0:.2f}–{self.t1:.2f} s ({self.duration:.1f} s{axis})"


@dataclass(frozen=True)
class Plan:
    """Estimation segment, validation segment (None: split the estimation one), notes."""

    est: Segment
    val: Segment | None
    notes: tuple[str, ...] = ()


def flying(log: FlightLog) -> tuple[list[tuple[float, float]], list[str]]:
    """Intervals in which the vehicle was armed and airborne, and how that was decided."""
    notes = []
    if log.armed and log.airborne:
        return intersect(log.armed, log.airborne), notes
    if log.airborne:
        return list(log.airborne), ["the log does not say when the vehicle was armed: "
                                    "its airborne stretches are used"]  # fmt: skip
    if log.armed:
        return list(log.armed), ["the log does not say when the vehicle was airborne: its "
                                 "armed stretches are used (take-off and landing included)"]  # fmt: skip
    return [], ["the log says neither when the vehicle was armed nor when it flew"]


def _mode_intervals(log: FlightLog, names: tuple[str, ...]) -> list[tuple[float, float, str]]:
    out = []
    for i, m in enumerate(log.modes):
        if m.name in names:
            end = log.modes[i + 1].t if i + 1 < len(log.modes) else log.t_end
            out.append((m.t, end, m.name))
    return out


def _clip(seg: Segment, fly: list[tuple[float, float]]) -> Segment | None:
    pieces = intersect([(seg.t0, seg.t1)], fly)
    if not pieces:
        return None
    a, b = max(pieces, key=lambda p: p[1] - p[0])
    return Segment(a, b, seg.kind, seg.axis, seg.power, seg.note)


def excitation_segments(log: FlightLog) -> list[Segment]:
    """The autopilot's own excitation (SYSTEMID, AUTOTUNE, PX4 autotune), in time order."""
    segs: list[Segment] = []
    sidd = log.topics.get("SIDD")
    sids = log.topics.get("SIDS")
    for t0, t1, name in _mode_intervals(log, ("SYSTEMID", "AUTOTUNE")):
        axis = None
        note = ""
        mode_t0 = t0
        if name == "SYSTEMID":
            if sidd is not None:
                # the sweep itself: where the excitation target moves (the mode may last longer)
                sel = (sidd.t >= t0) & (sidd.t <= t1)
                if "Targ" in sidd.fields:
                    sel &= np.asarray(sidd["Targ"]) != 0
                inside = sidd.t[sel]
                if inside.size:
                    t0, t1 = float(inside[0]), float(inside[-1])
            if sids is not None:
                starts = (sids.t >= mode_t0 - 0.5) & (sids.t <= t1)
                if np.any(starts):
                    code = int(np.asarray(sids["Ax"])[starts][0])
                    axis = SID_AXES.get(code)
                    note = f"SID_AXIS {code}"
        segs.append(Segment(t0, t1, name, axis, note=note))
    status = log.topics.get("autotune_attitude_control_status")
    if status is not None and "state" in status.fields:
        segs += _px4_autotune(status)
    return sorted(segs, key=lambda s: s.t0)


def _px4_autotune(status) -> list[Segment]:
    # the state numbers differ between PX4 versions: find the excited stretches by the
    # rate set-point the autotune commands instead
    state = np.asarray(status["state"]).astype(int)
    sp = np.column_stack([np.asarray(status.fields.get(f"rate_sp[{i}]", np.zeros(state.size)))
                          for i in range(3)])  # fmt: skip
    edges = np.flatnonzero(np.diff(np.concatenate([[-1], state, [-1]])))
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        moving = np.abs(sp[a:b]).mean(axis=0)
        if b - a < 2 or moving.max() <= 1e-6:
            continue
        out.append(Segment(float(status.t[a]), float(status.t[b - 1]), "PX4 autotune",
                           _PX4_AXES[int(np.argmax(moving))], note=f"state {state[a]}"))  # fmt: skip
    return out


def _power(log: FlightLog, choice: SignalChoice, seg: Segment) -> tuple[float, int]:
    t, u, _ = si_values(log, choice.input)
    sel = (t >= seg.t0) & (t <= seg.t1)
    n = int(np.count_nonzero(sel))
    if n < 3:
        return 0.0, n
    v = u[sel]
    tt = t[sel] - t[sel][0]
    trend = np.polyval(np.polyfit(tt, v, 1), tt) if np.ptp(tt) > 0 else v.mean()
    return float(np.var(v - trend)), n


def _minus(fly: list[tuple[float, float]], cuts: list[Segment]) -> list[tuple[float, float]]:
    """``fly`` without the stretches of ``cuts``."""
    out = list(fly)
    for c in cuts:
        nxt = []
        for a, b in out:
            if c.t1 <= a or c.t0 >= b:
                nxt.append((a, b))
                continue
            if c.t0 > a:
                nxt.append((a, c.t0))
            if c.t1 < b:
                nxt.append((c.t1, b))
        out = nxt
    return out


def airborne_segments(
    log: FlightLog, choice: SignalChoice, fly, exclude: list[Segment] = ()
) -> list[Segment]:
    """Airborne pieces of about :data:`CHUNK_S` s, most input power first.

    Stretches in ``exclude`` (another axis's excitation) are left out.
    """
    t_in = log.topic(choice.input.topic).t
    if t_in.size < 2:
        return []
    # only where the input was logged at all (a cut log may hold the state events beyond it)
    fly = intersect(list(fly), [(float(t_in.min()), float(t_in.max()))])
    out = []
    for a, b in _minus(fly, list(exclude)):
        n = max(1, int(round((b - a) / CHUNK_S)))
        edges = np.linspace(a, b, n + 1)
        for t0, t1 in zip(edges[:-1], edges[1:], strict=True):
            if t1 - t0 >= MIN_SEGMENT_S:
                out.append(Segment(float(t0), float(t1), "airborne"))
    scored = []
    for s in out:
        p, n = _power(log, choice, s)
        if n >= 50 and p > 0:
            scored.append(Segment(s.t0, s.t1, s.kind, None, p))
    return sorted(scored, key=lambda s: -s.power)


def find_segments(log: FlightLog, choice: SignalChoice) -> tuple[list[Segment], list[str]]:
    """The segments for ``choice.axis``: excitation ones where the log has them, else airborne.

    Returns the segments (best first) and notes on what was left out and why.
    """
    fly, notes = flying(log)
    if not fly:
        return [], notes
    usable = []
    others = []
    for s in excitation_segments(log):
        c = _clip(s, fly)
        if c is None or c.duration < MIN_SEGMENT_S:
            notes.append(f"{s.describe()} left out: not while armed and airborne")
            continue
        p, n = _power(log, choice, c)
        if n < 50:
            notes.append(f"{c.describe()} left out: {n} {choice.input.topic} records in it")
            continue
        c = Segment(c.t0, c.t1, c.kind, c.axis, p, c.note)
        (usable if c.axis in (None, choice.axis) else others).append(c)
    if usable:
        return sorted(usable, key=lambda s: (-s.duration, s.t0)), notes
    if others:
        axes = sorted({s.axis for s in others})
        notes.append(f"the log's excitation segments excite {', '.join(axes)}, not "
                     f"{choice.axis}: the airborne stretches outside them are used")  # fmt: skip
    segs = airborne_segments(log, choice, fly, others)
    if not segs:
        total = sum(b - a for a, b in fly)
        spans = ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in fly[:3])
        notes.append(f"airborne for {total:.1f} s in all ({spans}), no stretch of at least "
                     f"{MIN_SEGMENT_S:g} s with 50 {choice.input.topic} records")  # fmt: skip
    return segs, notes


def plan(
    log: FlightLog, choice: SignalChoice, window: tuple[float, float] | None = None
) -> tuple[Plan, list[Segment]]:
    """Estimation and validation segments for ``choice``; also every segment found.

    Raises
    ------
    LogError
        When the log has no airborne data for the signals (or ``window`` lies outside them).
    """
    segs, notes = find_segments(log, choice)
    if window is not None:
        t0, t1 = window
        if not t1 > t0:
            raise LogError(f"--window {t0:g}:{t1:g}: the end must be after the start")
        fly, fly_notes = flying(log)
        seg = Segment(t0, t1, "window", choice.axis)
        if not fly:
            return Plan(seg, None, tuple(fly_notes + ["the window is used as given"])), segs
        c = _clip(seg, fly)
        if c is None or c.duration < MIN_SEGMENT_S:
            raise LogError(f"{log.path.name}: the window {t0:g}–{t1:g} s is not while the "
                           "vehicle was armed and airborne")  # fmt: skip
        extra = [] if (c.t0, c.t1) == (t0, t1) else [
            f"the window is cut to {c.t0:.2f}–{c.t1:.2f} s, where the vehicle was flying"]  # fmt: skip
        return Plan(c, None, tuple(extra)), segs
    if not segs:
        why = "; ".join(notes) if notes else "no stretch with enough records"
        raise LogError(f"{log.path.name}: no airborne data for {choice.axis} ({why})")
    if len(segs) >= 2:
        return Plan(segs[0], segs[1], tuple(notes)), segs
    return Plan(segs[0], None, tuple(notes)), segs


def parse_window(text: str) -> tuple[float, float]:
    """``"T0:T1"`` (seconds since boot) → (t0, t1)."""
    try:
        a, b = text.split(":")
        t0, t1 = float(a), float(b)
    except ValueError:
        raise LogError(f"--window {text!r}: give T0:T1 in seconds, e.g. 120:150") from None
    if not (np.isfinite(t0) and np.isfinite(t1)):
        raise LogError(f"--window {text!r}: give finite times")
    return t0, t1
