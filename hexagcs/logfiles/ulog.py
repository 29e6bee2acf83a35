"""PX4 ULog (``.ulg``) files, read through pyulog (PX4's own parser).

Each logged topic instance becomes a :class:`~hexagcs.logfiles.flightlog.Topic` (instance 0
keeps the topic's name, others are ``name.N``), timed by its ``timestamp`` (µs since
boot → s). ULog does not store units; the units of the fields identification uses are
those of PX4's message definitions (``msg/*.msg``), listed in :data:`UNITS`, and fields
named with a unit suffix (``gyro_rad``, ``accelerometer_m_s2``) get it from the suffix.
PX4 logs the attitude and its set-point as quaternions (``vehicle_attitude.q``,
``vehicle_attitude_setpoint.q_d``; the Euler set-points ``roll_body``/``pitch_body``/
``yaw_body`` only up to v1.13): each topic that has one gets its Euler angles as fields
of their own (:func:`euler_from_quaternion`; ``roll``/``pitch``/``yaw`` of the attitude,
``roll_body``/``pitch_body``/``yaw_body`` of a set-point that lacks them), in rad.
Parameters are the initial ones updated by the logged changes; modes come from
``vehicle_status.nav_state``, armed from ``vehicle_status.arming_state`` and airborne from
``vehicle_land_detected.landed``.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from hexagcs.logfiles.flightlog import (
    FlightLog,
    LogError,
    ModeChange,
    Provenance,
    Topic,
    intervals_from_events,
)

#: Topics read whatever is asked: modes, arming, landed state.
ALWAYS = ("vehicle_status", "vehicle_land_detected")

#: Units of fields in PX4's message definitions (topic → field prefix → unit).
UNITS: dict[str, dict[str, str]] = {
    "vehicle_angular_velocity": {"xyz": "rad/s", "xyz_derivative": "rad/s/s"},
    "vehicle_rates_setpoint": {"roll": "rad/s", "pitch": "rad/s", "yaw": "rad/s"},
    "vehicle_torque_setpoint": {"xyz": ""},  # normalised, -1…1
    "vehicle_thrust_setpoint": {"xyz": ""},
    "actuator_controls_0": {"control": ""},  # normalised, -1…1 (throttle 0…1)
    "vehicle_attitude": {"q": "", "roll": "rad", "pitch": "rad", "yaw": "rad"},
    "vehicle_attitude_setpoint": {
        "roll_body": "rad",
        "pitch_body": "rad",
        "yaw_body": "rad",
        "q_d": "",
    },
    "vehicle_angular_acceleration": {"xyz": "rad/s/s"},
}
_SUFFIX_UNITS = (("_rad_s", "rad/s"), ("_m_s2", "m/s/s"), ("_m_s", "m/s"), ("_rad", "rad/s"),
                 ("_deg", "deg"), ("_m", "m"), ("_hz", "Hz"), ("_v", "V"), ("_a", "A"))  # fmt: skip
#: PX4 nav_state numbers (vehicle_status.msg).
NAV_STATES = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER",
              5: "AUTO_RTL", 10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD",
              15: "STAB", 17: "AUTO_TAKEOFF", 18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET",
              20: "AUTO_PRECLAND", 21: "ORBIT", 22: "AUTO_VTOL_TAKEOFF"}  # fmt: skip
ARMING_STATE_ARMED = 2
_RELEASE_TYPES = {255: "", 192: "-rc", 128: "-beta", 64: "-alpha", 0: "-dev"}


#: Topic → (its quaternion field, the names of the Euler angles derived from it).
QUATERNIONS = {
    "vehicle_attitude": ("q", ("roll", "pitch", "yaw")),
    "vehicle_attitude_setpoint": ("q_d", ("roll_body", "pitch_body", "yaw_body")),
}


def euler_from_quaternion(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll, pitch and yaw (rad, the Z-Y-X Euler sequence) of unit quaternions ``q``
    (n × 4, Hamilton ``w, x, y, z`` as PX4 logs them, body to NED), as PX4's
    ``matrix::Eulerf`` of its attitude gives them away from pitch ±90°."""
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = (q / np.where(norm > 0, norm, 1.0)).T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _with_euler(name: str, fields: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``fields`` of topic ``name`` with the Euler angles of its quaternion (see
    :data:`QUATERNIONS`) where it has one and not those angles already."""
    if name not in QUATERNIONS:
        return fields
    qname, names = QUATERNIONS[name]
    parts = [f"{qname}[{i}]" for i in range(4)]
    if not all(p in fields for p in parts) or all(n in fields for n in names):
        return fields
    q = np.column_stack([np.asarray(fields[p], dtype=float) for p in parts])
    return {**fields, **dict(zip(names, euler_from_quaternion(q), strict=True))}


def _unit(topic: str, field: str) -> str:
    base = re.sub(r"\[\d+\]$", "", field)
    known = UNITS.get(topic, {})
    if base in known:
        return known[base]
    # gyro_rad[0] is a rate (rad/s) in sensor_combined: PX4 names it after the radian
    if topic == "sensor_combined" and base == "gyro_rad":
        return "rad/s"
    for suffix, unit in _SUFFIX_UNITS:
        if base.endswith(suffix):
            return unit
    if base in ("timestamp", "timestamp_sample"):
        return "s"
    return ""


def _scale(field: str) -> float:
    return 1e-6 if re.sub(r"\[\d+\]$", "", field) in ("timestamp", "timestamp_sample") else 1.0


def _version(info: dict) -> str:
    rel = info.get("ver_sw_release")
    if isinstance(rel, int | np.integer) and rel:
        rel = int(rel)
        major, minor, patch, kind = rel >> 24, (rel >> 16) & 255, (rel >> 8) & 255, rel & 255
        return f"v{major}.{minor}.{patch}" + _RELEASE_TYPES.get(kind, f"-{kind}")
    return str(info.get("ver_sw", ""))[:8]


def _frame(params: dict) -> str:
    parts = []
    if "MAV_TYPE" in params:
        from pymavlink.dialects.v20 import common

        v = int(params["MAV_TYPE"])
        enum = common.enums["MAV_TYPE"].get(v)
        name = enum.name.removeprefix("MAV_TYPE_") if enum is not None else str(v)
        parts.append(f"MAV_TYPE {v} ({name})")
    if "SYS_AUTOSTART" in params:
        parts.append(f"SYS_AUTOSTART {int(params['SYS_AUTOSTART'])}")
    return ", ".join(parts)


def _open(path: Path, names: list[str] | None):
    """pyulog's reading of ``path`` and the warnings it printed while reading it."""
    from pyulog import ULog

    said = io.StringIO()
    try:
        # pyulog prints what it finds wrong with a file; it becomes a note of the log
        # instead of lines among the command's output.
        with contextlib.redirect_stdout(said):
            u = ULog(os.fspath(path), names, disable_str_exceptions=True)
    except FileNotFoundError:
        raise LogError(f"no such file: {path}") from None
    except Exception as exc:  # pyulog raises bare Exceptions and struct errors on broken files
        raise LogError(f"{path}: cannot read the ULog ({exc})") from None
    return u, [line.strip() for line in said.getvalue().splitlines() if line.strip()]


def _numeric(values: Iterable[tuple], skipped: set[str]) -> Iterable[tuple]:
    """The entries of ``values`` whose last item is a number; names of the others into
    ``skipped``. A parameter is int32 or float in ULog; one defined otherwise (a damaged
    definition, ``char[4] BAT1_N_CELLS``) has no value hexagcs can use."""
    for entry in values:
        v = entry[-1]
        if isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool):
            yield entry
        else:
            skipped.add(str(entry[-2]))


def load(path: str | os.PathLike, types: Iterable[str] | None = None) -> FlightLog:
    """Read a ULog into a :class:`~hexagcs.logfiles.flightlog.FlightLog`.

    Parameters
    ----------
    types
        Topic names to read (e.g. ``("vehicle_torque_setpoint",)``); None reads all.
        vehicle_status and vehicle_land_detected are always read.
    """
    path = Path(path)
    names = None if types is None else sorted(set(types) | set(ALWAYS))
    u, said = _open(path, names)
    try:
        return _flight_log(path, u, said)
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        # What pyulog read of a damaged file can still be inconsistent in ways it does not
        # check (a topic without its timestamp, fields of unequal length).
        raise LogError(f"{path}: the ULog is damaged: {type(exc).__name__}: {exc}") from None


def _flight_log(path: Path, u, said: list[str]) -> FlightLog:
    """The :class:`FlightLog` of what pyulog read of ``path``; ``said``: its warnings."""
    notes = []
    if said:
        notes.append(f"pyulog: {len(said)} warning(s) reading the file, first: {said[0]}")
    topics: dict[str, Topic] = {}
    untimed = []
    for d in u.data_list:
        key = d.name if d.multi_id == 0 else f"{d.name}.{d.multi_id}"
        fields = _with_euler(d.name, {k: np.asarray(v) for k, v in d.data.items()})
        if "timestamp" not in fields:
            untimed.append(key)
            continue
        t = fields["timestamp"].astype(np.float64) * 1e-6
        topics[key] = Topic(key, t, fields, {k: _unit(d.name, k) for k in fields},
                            {k: _scale(k) for k in fields})  # fmt: skip
    if untimed:
        notes.append(f"topics without a timestamp skipped: {', '.join(sorted(untimed))}")
    skipped: set[str] = set()
    params = {k: float(v) for k, v in _numeric(u.initial_parameters.items(), skipped)}
    history: dict[str, list[tuple[float, float]]] = {}
    for ts, name, value in _numeric(u.changed_parameters, skipped):
        history.setdefault(name, [(0.0, params.get(name, float(value)))]).append(
            (ts * 1e-6, float(value)))  # fmt: skip
        params[name] = float(value)
    if skipped:
        notes.append(
            f"parameters defined as no number skipped (a damaged definition): "
            f"{', '.join(sorted(skipped)[:5])}{' …' if len(skipped) > 5 else ''}; "
            "their values in the log are not used"
        )
    info = u.msg_info_dict
    prov = Provenance(
        autopilot="PX4", vehicle=str(info.get("sys_name", "PX4")), version=_version(info),
        frame=_frame(params), board=str(info.get("ver_hw", "")),
    )  # fmt: skip
    t0, t1 = u.start_timestamp * 1e-6, u.last_timestamp * 1e-6
    log = FlightLog(path=path, kind="ulog", provenance=prov, topics=topics, params=params,
                    param_history=history, t_end=t1)  # fmt: skip
    status = topics.get("vehicle_status")
    if status is not None:
        log.modes = _modes(status)
        armed = status["arming_state"] == ARMING_STATE_ARMED
        ch = np.flatnonzero(np.diff(np.concatenate([[not armed[0]], armed])))
        log.armed = intervals_from_events(status.t[ch], armed[ch], t0, t1)
    land = topics.get("vehicle_land_detected")
    if land is not None and "landed" in land.fields:
        flying = np.asarray(land["landed"]) == 0
        ch = np.flatnonzero(np.diff(np.concatenate([[not flying[0]], flying])))
        log.airborne = intervals_from_events(land.t[ch], flying[ch], t0, t1)
    elif status is None:
        log.airborne = _airborne_from_messages(u.logged_messages, t0, t1)
        if log.airborne:
            notes.append("airborne from commander's logged messages (Takeoff/Landing detected)")
    log.notes.extend(notes)
    if getattr(u, "file_corruption", False):
        log.notes.append("pyulog found the file corrupt or cut off: read up to the damage")
    dropped = getattr(u, "dropouts", [])
    if dropped:
        lost = sum(getattr(d, "duration", 0) for d in dropped)
        log.notes.append(f"{len(dropped)} logging dropout(s), {lost} ms lost")
    return log


#: What PX4's commander logs when its land detector changes its mind.
TAKEOFF_TEXT = "Takeoff detected"
LANDING_TEXT = "Landing detected"


def _airborne_from_messages(messages, t0: float, t1: float) -> list[tuple[float, float]]:
    """Airborne stretches from the commander's logged messages, for a log without
    vehicle_status and vehicle_land_detected (a logging profile without PX4's default set,
    such as system identification and high rate only): from each "Takeoff detected" to the
    next "Landing detected" or the end of the log."""
    times, flying = [], []
    for m in messages:
        text = str(getattr(m, "message", ""))
        if TAKEOFF_TEXT in text or LANDING_TEXT in text:
            times.append(m.timestamp * 1e-6)
            flying.append(TAKEOFF_TEXT in text)
    if not times:
        return []
    return intervals_from_events(np.asarray(times), np.asarray(flying), t0, t1)


def _modes(status: Topic) -> list[ModeChange]:
    nav = np.asarray(status["nav_state"]).astype(int)
    ch = np.flatnonzero(np.diff(np.concatenate([[-1], nav])))
    return [ModeChange(float(status.t[i]), int(nav[i]), NAV_STATES.get(int(nav[i]), f"NAV{nav[i]}"))
            for i in ch]  # fmt: skip
