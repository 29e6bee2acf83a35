"""What hexagcs keeps of a flight log, whichever autopilot wrote it.

A :class:`FlightLog` is a set of :class:`Topic` time series (seconds since boot, the
fields with their units), the vehicle's parameters, its flight-mode changes and where the
log came from (:class:`Provenance`). The DataFlash and ULog readers fill it; signal
choice, windows and identification read only this.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexagcs.errors import FileFormatError


class LogError(FileFormatError):
    """A log file that cannot be read, or holds nothing usable for the request."""


@dataclass(frozen=True)
class Provenance:
    """Which autopilot flew the log.

    Attributes
    ----------
    autopilot
        ``"ArduPilot"`` or ``"PX4"``.
    vehicle
        Firmware flavour: ``"ArduCopter"``, ``"ArduPlane"``… or PX4's ``sys_name``.
    version
        Firmware version, e.g. ``"4.3.7"`` or ``"v1.14.0"``.
    frame
        Frame description: ArduPilot's ``"QUAD/X"`` banner or PX4's airframe (SYS_AUTOSTART,
        MAV_TYPE).
    board
        Hardware, e.g. ``"CubeOrange"``, ``"SITL"``.
    """

    autopilot: str
    vehicle: str = ""
    version: str = ""
    frame: str = ""
    board: str = ""

    def describe(self) -> str:
        """One line for a report: ``ArduCopter 4.3.7 (ArduPilot), frame QUAD/X, CubeOrange``."""
        head = " ".join(p for p in (self.vehicle or self.autopilot, self.version) if p)
        if self.vehicle and self.vehicle != self.autopilot:
            head += f" ({self.autopilot})"
        parts = [head]
        if self.frame:
            parts.append(f"frame {self.frame}")
        if self.board:
            parts.append(self.board)
        return ", ".join(parts)


@dataclass(frozen=True)
class Topic:
    """One message type (DataFlash) or topic instance (ULog) as columns.

    Attributes
    ----------
    name
        ``"RATE"``, ``"vehicle_angular_velocity"``; a ULog multi-instance topic other than
        instance 0 is named ``"topic.N"``; a DataFlash message with an instance field (IMU)
        keeps all instances in one topic, see ``instance``.
    t
        Sample times in seconds since the autopilot booted (float64).
    fields
        Column name → values in the units the log stored them in (as the field's own
        reader gives them: DFReader's for DataFlash, pyulog's for ULog).
    units
        Column name → unit label as the log states it (``"deg/s"``, ``"rad/s"``, ``""``).
    scale
        Column name → the factor that turns the stored value into ``units`` (DataFlash's
        MULT ids, e.g. 1e-6 for TimeUS; 1.0 where the log says nothing).
    instance
        Name of the field that tells instances apart (DataFlash ``#`` unit), or None.
    """

    name: str
    t: np.ndarray
    fields: Mapping[str, np.ndarray]
    units: Mapping[str, str] = field(default_factory=dict)
    scale: Mapping[str, float] = field(default_factory=dict)
    instance: str | None = None

    def __len__(self) -> int:
        return len(self.t)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.fields[name]
        except KeyError:
            have = ", ".join(self.fields)
            raise LogError(f"{self.name} has no field {name!r} (fields: {have})") from None

    def unit(self, name: str) -> str:
        """The unit of field ``name`` (after ``scale``); ``""`` when the log gives none."""
        return self.units.get(name, "")

    def select(self, mask: np.ndarray) -> Topic:
        """The rows where ``mask`` is true (e.g. one instance)."""
        return Topic(self.name, self.t[mask], {k: v[mask] for k, v in self.fields.items()},
                     self.units, self.scale, self.instance)  # fmt: skip

    def of_instance(self, value: int) -> Topic:
        """The rows of one instance (IMU 0, …); the topic itself when it has no instances."""
        if self.instance is None:
            return self
        return self.select(np.asarray(self.fields[self.instance]) == value)


@dataclass(frozen=True)
class ModeChange:
    """A flight-mode change: time (s since boot), the autopilot's mode number and name."""

    t: float
    number: int
    name: str
    reason: int | None = None


@dataclass
class FlightLog:
    """A flight log read by :func:`hexagcs.logfiles.load`.

    Attributes
    ----------
    path
        The file it came from.
    kind
        ``"dataflash"`` or ``"ulog"``.
    provenance
        Autopilot, version, frame, board.
    topics
        Name → :class:`Topic` (only the ones asked for, when the reader was told).
    params
        Parameters as the log last states them (DataFlash PARM, ULog's initial
        parameters updated by in-flight changes).
    param_history
        Name → ``(t, value)`` of every record of the parameters that the log states more
        than once (in-flight changes), in time order.
    modes
        Flight-mode changes in time order.
    armed
        ``(t0, t1)`` intervals (s) in which the vehicle was armed, as far as the log says.
    airborne
        ``(t0, t1)`` intervals in which it was flying (not landed), as far as the log says.
    notes
        Things the reader skipped or repaired (bad bytes, truncated records), one line each.
    """

    path: Path
    kind: str
    provenance: Provenance
    topics: dict[str, Topic] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)
    param_history: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    modes: list[ModeChange] = field(default_factory=list)
    armed: list[tuple[float, float]] = field(default_factory=list)
    airborne: list[tuple[float, float]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    t_end: float = 0.0

    def topic(self, name: str) -> Topic:
        """The topic ``name``, or a one-line :class:`LogError` naming what the log has."""
        try:
            return self.topics[name]
        except KeyError:
            raise LogError(f"{self.path.name}: no {name} records in the log") from None

    def tables(self, names: Iterable[str] | None = None) -> dict[str, dict[str, np.ndarray]]:
        """The topics as ``{name: {field: values, "TimeUS": µs since boot}}`` (only
        ``names`` where given): the view a campaign's datasets are cut from by ``(topic,
        field)``, whichever format the log is in.

        The columns are the topic's own arrays. ``TimeUS`` is DataFlash's own column where
        the topic has it, a ULog topic's ``timestamp`` (µs as well), else the topic's time.
        """
        want = None if names is None else set(names)
        out = {}
        for name, topic in self.topics.items():
            if want is not None and name not in want:
                continue
            cols = dict(topic.fields)
            if "TimeUS" not in cols:
                cols["TimeUS"] = (np.asarray(cols["timestamp"], dtype=np.int64)
                                  if "timestamp" in cols
                                  else np.rint(topic.t * 1e6).astype(np.int64))  # fmt: skip
            out[name] = cols
        return out

    def param(self, name: str, default: float | None = None) -> float | None:
        """A parameter's last logged value, or ``default``."""
        return self.params.get(name, default)

    def param_at(self, name: str, t: float) -> float | None:
        """A parameter's value at time ``t`` (s), following in-flight changes.

        Before its first record a parameter has the value of that first record (the
        autopilot had it since boot; the log writes all parameters at its start).
        """
        history = self.param_history.get(name)
        if not history:
            return self.params.get(name)
        value = history[0][1]
        for tc, v in history:
            if tc > t:
                break
            value = v
        return value

    def mode_at(self, t: float) -> ModeChange | None:
        """The mode the vehicle was in at ``t`` (None before the first logged change)."""
        current = None
        for m in self.modes:
            if m.t > t:
                break
            current = m
        return current


#: A step between two records of one type longer than this (s) is no pause of logging but
#: a broken clock: a flight log of many hours is one of a few records per second at least.
MAX_TIME_STEP_S = 3600.0


def clock_trouble(t: np.ndarray) -> tuple[str, float, bool] | None:
    """What is wrong with the time stamps ``t`` of one record type in logged order, or None.

    Returns the description, the time (s) where it first goes wrong and whether it runs
    backwards (True) or jumps forward by more than :data:`MAX_TIME_STEP_S` (False).
    Sorting such times would interleave records of two clocks, and a jump puts the
    resampled time base across years: the models from either would be wrong.
    """
    t = np.asarray(t, dtype=float)
    t = t[np.isfinite(t)]
    d = np.diff(t)
    back = np.flatnonzero(d < 0)
    if back.size:
        i = int(back[0])
        return (f"time stamps run backwards {back.size} time(s), first from {t[i]:.3f} s to "
                f"{t[i + 1]:.3f} s", float(t[i]), True)  # fmt: skip
    jump = np.flatnonzero(d > MAX_TIME_STEP_S)
    if jump.size:
        i = int(jump[0])
        return f"time stamps jump by {d[i]:.3g} s after {t[i]:.3f} s", float(t[i]), False
    return None


def intervals_from_events(
    times: np.ndarray, states: np.ndarray, t_start: float, t_end: float
) -> list[tuple[float, float]]:
    """Intervals where a two-state signal was on, from the times it was set on or off.

    The state before the first event is taken as the opposite of that event (a log that
    starts with a disarm was armed before it). Without events: no interval.
    """
    times = np.asarray(times, dtype=float)
    states = np.asarray(states, dtype=bool)
    if times.size == 0:
        return []
    order = np.argsort(times, kind="stable")
    times, states = times[order], states[order]
    out = []
    on_since = float(t_start) if not states[0] else None
    for tc, s in zip(times, states, strict=True):
        if s and on_since is None:
            on_since = tc
        elif not s and on_since is not None:
            out.append((float(on_since), float(tc)))
            on_since = None
    if on_since is not None:
        out.append((on_since, float(t_end)))
    return [(a, b) for a, b in out if b > a]


def intersect(
    a: list[tuple[float, float]], b: list[tuple[float, float]]
) -> list[tuple[float, float]]:
    """Intersection of two sorted lists of intervals."""
    out = []
    for a0, a1 in a:
        for b0, b1 in b:
            lo, hi = max(a0, b0), min(a1, b1)
            if hi > lo:
                out.append((lo, hi))
    return sorted(out)
