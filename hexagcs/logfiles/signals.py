"""Which logged fields are a rate model's input and output, per autopilot, in SI units.

ArduPilot (DataFlash)
    ``RATE.ROut``/``POut``/``YOut`` (the rate controller's output, normalised to ±1) →
    ``RATE.R``/``P``/``Y`` (deg/s, converted to rad/s), in SYSTEMID flights and otherwise.
    Where the PID messages (``PIDR``/``PIDP``/``PIDY``) are logged at least twice as fast
    as RATE, their terms ``P+I+D+FF`` (the same output) → ``Act`` (rad/s, AC_PID's input)
    are used instead; where RATE is missing in a SYSTEMID flight, ``SIDD.Gx``/``Gy``/``Gz``
    (deg/s) are the output.
PX4 (ULog)
    ``vehicle_torque_setpoint.xyz[i]`` (normalised) → ``vehicle_angular_velocity.xyz[i]``
    (rad/s); older logs: ``actuator_controls_0.control[i]`` → the same, or
    ``sensor_combined.gyro_rad[i]`` where vehicle_angular_velocity is not logged. Without
    any torque topic: ``vehicle_rates_setpoint.roll``/``pitch``/``yaw`` → the rate, a
    closed-loop model (set-point to rate), flagged as such.

Any choice can be overridden by name (``RATE.ROut``, ``vehicle_torque_setpoint.xyz[0]``,
``PIDR.P+I+D+FF``: several fields of one topic joined with ``+`` are summed).

Time base (:data:`METHOD`): input and output are linearly interpolated onto one uniform
grid at the slower of their two median logging rates in the window, spanning the time both
were logged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexagcs.autopilots import log_profile
from hexagcs.logfiles.flightlog import FlightLog, LogError

AXES = ("roll", "pitch", "yaw")
METHOD = (
    "linear interpolation of input and output onto a uniform grid at the slower of their "
    "two median logging rates in the window"
)
#: Unit label → (factor to SI, SI label).
SI_UNITS = {
    "deg": (math.pi / 180, "rad"), "degheading": (math.pi / 180, "rad"),
    "deg/s": (math.pi / 180, "rad/s"), "deg/s/s": (math.pi / 180, "rad/s/s"),
    "rad": (1.0, "rad"), "rad/s": (1.0, "rad/s"), "rad/s/s": (1.0, "rad/s/s"),
    "m": (1.0, "m"), "m/s": (1.0, "m/s"), "m/s/s": (1.0, "m/s/s"), "s": (1.0, "s"),
    "Hz": (1.0, "Hz"), "": (1.0, ""),
}  # fmt: skip
#: Units ArduPilot's FMTU leaves blank: AC_PID logs its target and measurement as it runs
#: them, in rad/s for the rate controllers.
KNOWN_UNITS = {f"PID{a}": {"Tar": "rad/s", "Act": "rad/s", "Err": "rad/s"} for a in "RPY"}


@dataclass(frozen=True)
class Signal:
    """A logged signal: one field of a topic, or the sum of several (``PIDR.P+I+D+FF``)."""

    topic: str
    fields: tuple[str, ...]

    @property
    def label(self) -> str:
        return f"{self.topic}.{'+'.join(self.fields)}"

    @classmethod
    def parse(cls, text: str) -> Signal:
        """``"RATE.ROut"``, ``"vehicle_torque_setpoint.xyz[0]"``, ``"PIDR.P+I+D+FF"``."""
        topic, sep, fields = text.strip().rpartition(".")
        if not sep or not topic or not fields or any(not f for f in fields.split("+")):
            raise LogError(f"{text!r}: give a field as TOPIC.FIELD, e.g. RATE.ROut")
        return cls(topic, tuple(fields.split("+")))


@dataclass(frozen=True)
class SignalChoice:
    """The input and output of one axis, and why they were chosen."""

    axis: str
    input: Signal
    output: Signal
    closed_loop: bool = False
    why: str = ""


def has_fields(log: FlightLog, topic: str, *fields: str) -> bool:
    """True when ``topic`` has records with all of ``fields``."""
    t = log.topics.get(topic)
    return t is not None and len(t) > 0 and all(f in t.fields for f in fields)


def median_rate(log: FlightLog, topic: str) -> float:
    t = log.topics[topic].t
    return 1.0 / float(np.median(np.diff(t))) if t.size > 2 else 0.0


def choose(
    log: FlightLog, axis: str, input: str | None = None, output: str | None = None
) -> SignalChoice:
    """Input and output fields of ``axis`` for this log's autopilot (see the module doc).

    Raises
    ------
    LogError
        When the log has none of the fields the autopilot logs for rate models, or an
        override names a field the log does not have.
    """
    if axis not in AXES:
        raise LogError(f"unknown axis {axis!r}, use roll, pitch or yaw")
    profile = log_profile(log.kind)
    default = profile.default_signals(log, axis)
    u = Signal.parse(input) if input else (default.input if default else None)
    y = Signal.parse(output) if output else (default.output if default else None)
    if u is None or y is None:
        raise LogError(f"{log.path.name}: no {axis} rate-model signals in the log (needs "
                       f"{profile.log_needs}; "
                       "name them with --input/--output)")  # fmt: skip
    for s in (u, y):
        if not has_fields(log, s.topic, *s.fields):
            have = (
                ", ".join(log.topics[s.topic].fields) if s.topic in log.topics else "no such topic"
            )
            raise LogError(f"{log.path.name}: no field {s.label} in the log ({s.topic}: {have})")
    if default is not None and (u, y) == (default.input, default.output):
        return default
    closed = default.closed_loop if default is not None and u == default.input else False
    return SignalChoice(axis, u, y, closed, "chosen with --input/--output")


def si_values(log: FlightLog, signal: Signal) -> tuple[np.ndarray, np.ndarray, str]:
    """Times (s) and values of ``signal`` in SI units, and the SI unit label."""
    topic = log.topic(signal.topic)
    total = None
    unit = None
    for f in signal.fields:
        stated = topic.unit(f) or KNOWN_UNITS.get(signal.topic, {}).get(f, "")
        factor, si = SI_UNITS.get(stated, (1.0, stated))
        v = np.asarray(topic[f], dtype=float) * float(topic.scale.get(f, 1.0)) * factor
        total = v if total is None else total + v
        unit = si if unit is None else unit
    order = np.argsort(topic.t, kind="stable")
    return topic.t[order], total[order], unit or ""


@dataclass(frozen=True)
class Aligned:
    """Input and output of one window on one uniform time base (SI units).

    Attributes
    ----------
    t, u, y
        Grid times (s since boot) and the signals on them.
    fs
        Grid rate (Hz): the slower of ``input_hz`` and ``output_hz``.
    input_hz, output_hz
        Median logging rates of input and output in the window.
    u_unit, y_unit
        SI units (``""``: normalised, dimensionless).
    max_gap
        Longest interval without a record of input or output in the window (s).
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    fs: float
    input_hz: float
    output_hz: float
    u_unit: str
    y_unit: str
    max_gap: float
    method: str = METHOD


def _window(t: np.ndarray, v: np.ndarray, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    sel = (t >= t0) & (t <= t1)
    return t[sel], v[sel]


def _rate(t: np.ndarray) -> float:
    d = np.diff(t)
    d = d[d > 0]
    return 1.0 / float(np.median(d)) if d.size else 0.0


def align(log: FlightLog, choice: SignalChoice, t0: float, t1: float) -> Aligned:
    """Input and output of ``choice`` in ``[t0, t1]`` on one time base (:data:`METHOD`).

    Raises
    ------
    LogError
        When either signal has fewer than 10 records in the window.
    """
    tu, u, u_unit = si_values(log, choice.input)
    ty, y, y_unit = si_values(log, choice.output)
    tu, u = _window(tu, u, t0, t1)
    ty, y = _window(ty, y, t0, t1)
    for s, tt in ((choice.input, tu), (choice.output, ty)):
        if tt.size < 10:
            raise LogError(f"{log.path.name}: {s.label} has {tt.size} records in "
                           f"{t0:.2f}–{t1:.2f} s, too few for a model")  # fmt: skip
    fu, fy = _rate(tu), _rate(ty)
    fs = min(fu, fy)
    start, end = max(tu[0], ty[0]), min(tu[-1], ty[-1])
    n = int(np.floor((end - start) * fs + 1e-9)) + 1
    grid = start + np.arange(n) / fs
    gaps = [float(np.max(np.diff(tt))) for tt in (tu, ty)]
    return Aligned(
        t=grid, u=np.interp(grid, tu, u), y=np.interp(grid, ty, y), fs=fs, input_hz=fu,
        output_hz=fy, u_unit=u_unit, y_unit=y_unit, max_gap=max(gaps),
    )  # fmt: skip
