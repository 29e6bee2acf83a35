"""Mission files: the identification experiments of a campaign, validated before flight.

A mission is a TOML file (format in ``missions/README.md``): a ``[mission]`` table with
the flight settings and one ``[[manoeuvre]]`` table per experiment. :func:`load_mission`
parses and checks everything a flight would trip over (unknown keys, axes, inputs the
chosen path cannot fly, amplitudes beyond the angle bound, frequencies the logging rate
cannot carry, overlapping segments, numbers that are not finite or not within their
stated range) and reports each problem as ``file:line: field: message``.
:func:`check_params` holds ``[mission.params]`` to the parameters a vehicle has.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from difflib import get_close_matches
from pathlib import Path
from typing import Any

from hexagcs.autopilots.hexa_sitl import SID_AXES, SID_SIGNALS
from hexagcs.errors import FileFormatError

AXES = ("roll", "pitch", "yaw", "thrust")
INPUTS = ("angle", "rate", "output")
SIGNALS = ("chirp", "doublet", "step", "multisine")
USES = ("estimation", "validation")
PATHS = ("onboard", "pilot")

# The (axis, input) pairs a multirotor's cascade can be excited at, with hexa-sitl's
# SID_AXIS codes for them (its onboard excitation and its logs use these; other
# autopilots number them in their profiles).
SID_AXIS = SID_AXES
SID_SIGNAL = SID_SIGNALS

# Sane ranges of the mission's numbers (closed; units as in missions/README.md). A value
# outside is a typing mistake far more often than an intention, and a NaN or an infinity
# would silently switch a comparison (a safety bound) off.
MISSION_RANGES = {
    "rate_hz": (5.0, 400.0, "Hz"),
    "angle_limit_deg": (1.0, 60.0, "°"),
    "altitude_m": (1.0, 100.0, "m"),
    "settle_s": (0.0, 600.0, "s"),
    "gap_s": (0.0, 600.0, "s"),
    "seed": (0, 2**31 - 1, ""),
    "max_drift_m": (1.0, 1000.0, "m"),
    "abort_angle_deg": (1.0, 90.0, "°"),
}
DURATION_MAX_S = 3600.0
START_MAX_S = 7200.0
RATE_AMPLITUDE_MAX = 360.0  # deg/s
OUTPUT_AMPLITUDE_MAX = 50.0  # %
#: Set by the campaign runner for the flight only (and restored after): a mission may
#: not choose them, since they decide what happens when the ground station is lost.
RUNNER_PARAMS = ("RC_OVERRIDE_TIME", "FS_GCS_ENABLE", "FS_OPTIONS", "FS_GCS_TIMEOUT")

MISSION_KEYS = {
    "name": str,
    "description": str,
    "path": str,
    "rate_hz": (int, float),
    "angle_limit_deg": (int, float),
    "altitude_m": (int, float),
    "settle_s": (int, float),
    "gap_s": (int, float),
    "seed": int,
    "max_drift_m": (int, float),
    "abort_angle_deg": (int, float),
    "position_hold": bool,
    "manual_angle": bool,
    "params": dict,
    "points": dict,
}
MANOEUVRE_KEYS = {
    "name": str,
    "axis": str,
    "input": str,
    "signal": str,
    "amplitude": (int, float),
    "f_start_hz": (int, float),
    "f_stop_hz": (int, float),
    "duration_s": (int, float),
    "pulse_s": (int, float),
    "noise": (int, float),
    "noise_hz": (int, float),
    "fade_s": (int, float),
    "use": str,
    "start_s": (int, float),
    "filter_hz": (int, float),
    "group": str,
    "point": str,
}


@dataclass(frozen=True)
class Manoeuvre:
    """One excitation experiment on one axis."""

    name: str
    axis: str
    input: str
    signal: str
    amplitude: float  # deg (angle), deg/s (rate) or % (output)
    duration_s: float
    use: str = "estimation"
    f_start_hz: float = 0.1
    f_stop_hz: float = 5.0
    pulse_s: float = 1.0
    noise: float = 0.0
    noise_hz: float = 1.0
    fade_s: float = 0.0
    start_s: float | None = None
    filter_hz: float | None = None
    #: Manoeuvres of one group (consecutive in the file, each on its own axis, rate
    #: references on the pilot path) are flown at once: one flight of the sticks in the
    #: rate mode, every axis on its own signal, a dataset per manoeuvre ("" alone).
    group: str = ""
    #: The operating point it is flown at: a name of the mission's ``[mission.points]``,
    #: whose parameters the campaign sets in flight before it ("" the mission's own).
    point: str = ""

    @property
    def sid_axis(self) -> int:
        return SID_AXIS[(self.axis, self.input)]

    @property
    def length_s(self) -> float:
        """How long the signal runs (a doublet lasts six pulse widths)."""
        return 6.0 * self.pulse_s if self.signal == "doublet" else self.duration_s


@dataclass(frozen=True)
class Mission:
    """A validated mission."""

    name: str
    source: Path
    path: str
    rate_hz: float
    angle_limit_deg: float
    altitude_m: float
    settle_s: float
    gap_s: float
    seed: int
    max_drift_m: float
    abort_angle_deg: float
    position_hold: bool
    params: dict[str, float]
    manoeuvres: tuple[Manoeuvre, ...]
    description: str = ""
    #: Pilot path: angle manoeuvres fly in the autopilot's angle mode with manual throttle
    #: (STABILIZE, ``profile.pilot_angle_mode``) instead of the hover mode.
    manual_angle: bool = False
    text: str = field(default="", repr=False)
    # line of each [mission.params] entry in the file, for later checks' messages
    param_lines: dict[str, int] = field(default_factory=dict, repr=False, compare=False)
    # log the gyro fast (pre- and post-filter) for this flight, as the profile says
    # (``hexagcs autotune --filters``); restored with the other campaign settings
    fast_gyro_log: bool = False
    #: Operating points: name → parameters set in flight before the manoeuvres that name
    #: it (``point``), for the plant across the envelope (``hexagcs envelope``).
    points: dict[str, dict[str, float]] = field(default_factory=dict)

    def point_params(self, point: str) -> dict[str, float]:
        """The parameters a manoeuvre of ``point`` flies with ({} for the mission's own)."""
        return dict(self.points.get(point, {}))

    def schedule(self) -> list[tuple[Manoeuvre, float]]:
        """(manoeuvre, start time in s from the end of the settle phase), in flight order;
        the manoeuvres of a group start together, and the next after the longest."""
        out = []
        t = 0.0
        for members in self.flights():
            lead = members[0]
            start = lead.start_s if lead.start_s is not None else t
            out += [(m, start) for m in members]
            t = start + max(m.length_s for m in members) + self.gap_s
        return sorted(out, key=lambda p: p[1])

    def flights(self) -> list[tuple[Manoeuvre, ...]]:
        """The manoeuvres in file order as they are flown: a group's together, every other
        one alone."""
        out: list[tuple[Manoeuvre, ...]] = []
        for m in self.manoeuvres:
            if m.group and out and out[-1][0].group == m.group:
                out[-1] = (*out[-1], m)
            else:
                out.append((m,))
        return out

    def group_of(self, m: Manoeuvre) -> tuple[Manoeuvre, ...]:
        """The manoeuvres flown with ``m`` (``m`` first), itself alone when in no group."""
        for members in self.flights():
            if m in members:
                return (m, *(x for x in members if x is not m))
        return (m,)

    def lowest_excited_hz(self, axis: str) -> float | None:
        """The lowest frequency the estimation chirps and multisines of ``axis`` start at
        (Hz): below it identification extrapolates. None where no such manoeuvre flies
        the axis (a doublet or a step has no band the mission states)."""
        starts = [
            m.f_start_hz
            for m in self.manoeuvres
            if m.axis == axis and m.use == "estimation" and m.signal in ("chirp", "multisine")
        ]
        return min(starts) if starts else None

    def lowest_excited(self) -> dict[str, float]:
        """:meth:`lowest_excited_hz` of every axis that has one."""
        axes = dict.fromkeys(m.axis for m in self.manoeuvres)
        out = {ax: self.lowest_excited_hz(ax) for ax in axes}
        return {ax: f for ax, f in out.items() if f is not None}

    @property
    def flight_s(self) -> float:
        """Time from the start of the first manoeuvre to the end of the last."""
        sched = self.schedule()
        return max(s + m.length_s for m, s in sched) if sched else 0.0


class _Locator:
    """Finds the line of a key in the raw text, for error messages tomllib cannot give."""

    def __init__(self, text: str) -> None:
        self.lines = text.splitlines()
        self.tables: list[tuple[str, int]] = []
        for i, line in enumerate(self.lines, 1):
            m = re.match(r"\s*(\[\[?)\s*([A-Za-z0-9_.]+)\s*\]\]?", line)
            if m:
                self.tables.append((m.group(2), i))

    def has(self, table: str) -> bool:
        return any(name == table for name, _ in self.tables)

    def line(self, table: str, index: int, key: str | None) -> int:
        starts = [ln for name, ln in self.tables if name == table]
        if index >= len(starts):
            return 1
        start = starts[index]
        nxt = min([ln for _, ln in self.tables if ln > start] + [len(self.lines) + 1])
        if key is None:
            return start
        for ln in range(start, nxt):
            if re.match(rf"\s*{re.escape(key)}\s*=", self.lines[ln - 1]):
                return ln
        return start


class MissionError(FileFormatError):
    """A mission file that cannot be flown; the message lists every problem."""


def _check_types(table: dict, spec: dict, where, problems: list[str]) -> set[str]:
    """Report unknown keys, wrong types and non-finite numbers; returns the bad keys."""
    bad: set[str] = set()
    for key, value in table.items():
        if key not in spec:
            problems.append(where(key, f"unknown field '{key}'"))
            bad.add(key)
            continue
        want = spec[key]
        if (
            isinstance(value, bool)
            and want is not bool
            and bool not in (want if isinstance(want, tuple) else (want,))
        ) or not isinstance(value, want):
            problems.append(where(key, f"'{key}' must be {_type_name(want)}"))
            bad.add(key)
        elif isinstance(value, float) and not math.isfinite(value):
            problems.append(where(key, f"must be a finite number, not {value}"))
            bad.add(key)
    return bad


def _in_range(where, key: str, value: float, lo: float, hi: float, unit: str, problems) -> bool:
    """Report ``value`` outside [lo, hi]; True when it is inside."""
    if lo <= value <= hi:
        return True
    problems.append(where(key, f"{value:g} outside {lo:g}…{hi:g} {unit}".rstrip()))
    return False


def _type_name(t) -> str:
    ts = t if isinstance(t, tuple) else (t,)
    names = {
        int: "a number",
        float: "a number",
        str: "a string",
        bool: "true or false",
        dict: "a table",
    }
    return " or ".join(sorted({names[x] for x in ts}))


def _toml_error(exc: tomllib.TOMLDecodeError, source: Path) -> MissionError:
    # tomllib puts the position at the end of its message: lead with it as file:line.
    msg = str(exc)
    m = re.search(r"\s*\(at line (\d+), column \d+\)$", msg)
    if m:
        return MissionError(f"{source}:{m.group(1)}: {msg[: m.start()]}")
    return MissionError(f"{source}: {msg}")


def parse_mission(text: str, source: Path) -> Mission:
    """Parse and validate mission text; raises :class:`MissionError` listing all problems."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _toml_error(exc, source) from None
    loc = _Locator(text)
    problems: list[str] = []

    def at(table: str, index: int):
        def where(key: str | None, msg: str) -> str:
            line = loc.line(table, index, key)
            return f"{source}:{line}: {key}: {msg}" if key else f"{source}:{line}: {msg}"

        return where

    for key in data:
        if key not in ("mission", "manoeuvre"):
            problems.append(f"{source}:1: unknown table '{key}'")
    mtab = data.get("mission")
    if not isinstance(mtab, dict):
        raise MissionError(f"{source}:1: missing [mission] table")
    w = at("mission", 0)
    bad = _check_types(mtab, MISSION_KEYS, w, problems)

    def get(key, default):
        # Wrong types are already reported; fall back to the default to keep checking.
        return default if key in bad else mtab.get(key, default)

    def number(key: str, default: float) -> float:
        value = get(key, default)
        lo, hi, unit = MISSION_RANGES[key]
        return value if _in_range(w, key, value, lo, hi, unit, problems) else default

    path = get("path", "onboard")
    if path not in PATHS:
        problems.append(w("path", f"path must be one of {', '.join(PATHS)}, not '{path}'"))
    rate = float(number("rate_hz", 50.0))
    limit = float(number("angle_limit_deg", 25.0))
    altitude = float(number("altitude_m", 10.0))
    params, param_lines = _mission_params(mtab, bad, loc, source, w, problems)
    points = _mission_points(mtab, bad, loc, source, problems)

    raw = data.get("manoeuvre", [])
    if not isinstance(raw, list) or not raw:
        problems.append(f"{source}:1: no [[manoeuvre]] tables")
        raw = []
    manoeuvres: list[Manoeuvre] = []
    names: set[str] = set()
    for i, tab in enumerate(raw):
        wm = at("manoeuvre", i)
        before = len(problems)
        _check_types(tab, MANOEUVRE_KEYS, wm, problems)
        for req in ("name", "axis", "input", "signal", "amplitude"):
            if req not in tab:
                problems.append(wm(None, f"manoeuvre {i + 1}: missing field '{req}'"))
        if len(problems) > before:
            continue
        m = _manoeuvre(tab, wm, problems, path, rate, limit, names)
        if m is not None and m.point and m.point not in points:
            known = ", ".join(points) or "none"
            problems.append(wm("point", f"no operating point '{m.point}' in [mission.points] "
                                        f"(defined: {known})"))  # fmt: skip
        elif m is not None:
            manoeuvres.append(m)
    mission = Mission(
        name=str(get("name", source.stem)),
        source=source,
        path=path,
        rate_hz=rate,
        angle_limit_deg=limit,
        altitude_m=altitude,
        settle_s=float(number("settle_s", 5.0)),
        gap_s=float(number("gap_s", 5.0)),
        seed=int(number("seed", 0)),
        max_drift_m=float(number("max_drift_m", 50.0)),
        abort_angle_deg=float(get("abort_angle_deg", min(limit + 10.0, 90.0))),
        position_hold=bool(get("position_hold", True)),
        params=params,
        manoeuvres=tuple(manoeuvres),
        description=str(get("description", "")),
        manual_angle=bool(get("manual_angle", False)),
        text=text,
        param_lines=param_lines,
        points=points,
    )
    if "abort_angle_deg" in mtab and "abort_angle_deg" not in bad:
        lo, hi, unit = MISSION_RANGES["abort_angle_deg"]
        _in_range(w, "abort_angle_deg", mission.abort_angle_deg, lo, hi, unit, problems)
    _check_groups(mission, raw, at, problems)
    _check_overlaps(mission, raw, at, problems)
    if problems:
        raise MissionError(
            "; ".join(problems)
            if len(problems) == 1
            else f"{len(problems)} problems: " + "; ".join(problems)
        )
    return mission


def _mission_params(mtab, bad, loc, source, w, problems) -> tuple[dict[str, float], dict]:
    """The [mission.params] table (or an inline ``params = {…}``) with each entry's line."""
    table = mtab.get("params", {}) if "params" not in bad else {}
    params: dict[str, float] = {}
    lines: dict[str, int] = {}
    for name, value in table.items():
        if loc.has("mission.params"):
            lines[name] = loc.line("mission.params", 0, name)
        else:
            lines[name] = loc.line("mission", 0, "params")
        where = f"{source}:{lines[name]}: params.{name}"
        if isinstance(value, bool) or not isinstance(value, int | float):
            problems.append(f"{where}: must be a number")
        elif not math.isfinite(value):
            problems.append(f"{where}: must be a finite number, not {value}")
        elif name in RUNNER_PARAMS:
            problems.append(
                f"{where}: set by the campaign for the flight (ground-station failsafe "
                "and RC override) and restored after; not a mission parameter"
            )
        else:
            params[name] = float(value)
    return params, lines


def _mission_points(mtab, bad, loc, source, problems) -> dict[str, dict[str, float]]:
    """``[mission.points]``: name → {parameter: value}, each checked as [mission.params]."""
    table = mtab.get("points", {}) if "points" not in bad else {}
    line = loc.line("mission.points", 0, None) if loc.has("mission.points") else 1
    out: dict[str, dict[str, float]] = {}
    for name, entry in table.items():
        where = f"{source}:{line}: points.{name}"
        if not isinstance(entry, dict) or not entry:
            problems.append(f"{where}: must be a table of parameters, e.g. {{ SIM_MASS = 2.5 }}")
            continue
        values: dict[str, float] = {}
        for key, value in entry.items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                problems.append(f"{where}.{key}: must be a number")
            elif not math.isfinite(value):
                problems.append(f"{where}.{key}: must be a finite number, not {value}")
            elif key in RUNNER_PARAMS:
                problems.append(f"{where}.{key}: set by the campaign for the flight; not a "
                                "point's parameter")  # fmt: skip
            else:
                values[key] = float(value)
        out[str(name)] = values
    return out


def check_params(mission: Mission, known: Mapping[str, Any], vehicle: str) -> None:
    """Hold ``[mission.params]`` to the parameters a vehicle has.

    Parameters
    ----------
    mission : Mission
        A parsed mission.
    known : mapping
        Name → :class:`sitl.params.Param` (the value is range-checked too) or None (the
        name is checked only), e.g. the parameters a connected vehicle reported.
    vehicle : str
        What ``known`` describes, for the messages (the local vehicle's name, "the vehicle").

    Raises
    ------
    MissionError
        ``file:line: params.NAME: message`` for each unknown name or refused value.
    """
    problems = []
    entries = [
        (f"{mission.source}:{mission.param_lines.get(n, 1)}: params.{n}", n, x)
        for n, x in mission.params.items()
    ] + [
        (f"{mission.source}: points.{pt}.{n}", n, x)
        for pt, values in mission.points.items()
        for n, x in values.items()
    ]
    for where, name, value in entries:
        if name not in known:
            near = get_close_matches(name, list(known), n=1)
            hint = f" (did you mean {near[0]}?)" if near else ""
            problems.append(f"{where}: {vehicle} has no parameter {name}{hint}")
            continue
        spec = known[name]
        why = spec.check(value) if spec is not None else None
        if why:
            problems.append(f"{where}: {why.removeprefix(f'{name}: ')}")
    if problems:
        raise MissionError(
            problems[0]
            if len(problems) == 1
            else f"{len(problems)} problems: " + "; ".join(problems)
        )


def check_params_sitl(mission: Mission) -> None:
    """:func:`check_params` against the parameters of ``hexa-sitl`` (its registry)."""
    from hexagcs.autopilots import local_vehicle
    from sitl.params import registry

    check_params(mission, {p.name: p for p in registry()}, local_vehicle().name)


def _manoeuvre(tab: dict[str, Any], wm, problems, path, rate, limit, names) -> Manoeuvre | None:
    n0 = len(problems)
    name = tab["name"]
    if name in names:
        problems.append(wm("name", f"duplicate manoeuvre name '{name}'"))
    names.add(name)
    axis, inp, sig = tab["axis"], tab["input"], tab["signal"]
    if axis not in AXES:
        problems.append(wm("axis", f"unknown axis '{axis}' (one of {', '.join(AXES)})"))
    if inp not in INPUTS:
        problems.append(wm("input", f"unknown input '{inp}' (one of {', '.join(INPUTS)})"))
    if sig not in SIGNALS:
        problems.append(wm("signal", f"unknown signal '{sig}' (one of {', '.join(SIGNALS)})"))
    if len(problems) > n0:
        return None
    if (axis, inp) not in SID_AXIS:
        hint = (
            'yaw has no angle loop, use input = "rate"'
            if axis == "yaw"
            else ("thrust can only be excited at the controller output")
        )
        problems.append(wm("input", f"axis {axis} cannot take input '{inp}': {hint}"))
    # Roll and pitch rates on the pilot path are flown in the autopilot's rate mode (ACRO);
    # whether the vehicle has one is the connected vehicle's check (campaigns.limits).
    if path == "pilot" and not (axis in ("roll", "pitch", "yaw") and inp in ("angle", "rate")):
        problems.append(
            wm(
                "input",
                f"the pilot path flies stick references only (roll/pitch "
                f'angle or rate, yaw rate), not {axis} {inp}; use path = "onboard"',
            )
        )
    amp = float(tab["amplitude"])
    if amp <= 0:
        problems.append(wm("amplitude", "amplitude must be positive"))
    elif inp == "angle" and amp > limit:
        problems.append(wm("amplitude", f"amplitude {amp:g}° above the angle limit {limit:g}°"))
    elif inp == "output" and amp > OUTPUT_AMPLITUDE_MAX:
        problems.append(
            wm(
                "amplitude",
                f"amplitude {amp:g} % above the output limit {OUTPUT_AMPLITUDE_MAX:g} %",
            )
        )
    elif inp == "rate" and amp > RATE_AMPLITUDE_MAX:
        problems.append(
            wm("amplitude", f"amplitude {amp:g}°/s above the rate limit {RATE_AMPLITUDE_MAX:g}°/s")
        )
    f0 = float(tab.get("f_start_hz", 0.1))
    f1 = float(tab.get("f_stop_hz", 5.0))
    dur = float(tab.get("duration_s", 0.0))
    pulse = float(tab.get("pulse_s", 1.0))
    if sig in ("chirp", "multisine"):
        if not 0 < f0 < rate / 4.0:
            problems.append(wm("f_start_hz", f"{f0:g} outside (0, {rate / 4:g}) Hz"))
        elif f1 <= f0:
            problems.append(wm("f_stop_hz", f"need 0 < f_start_hz < f_stop_hz, got {f0:g}, {f1:g}"))
        if f1 > rate / 4.0:
            problems.append(
                wm(
                    "f_stop_hz",
                    f"stop frequency {f1:g} Hz above a quarter of the "
                    f"logging rate ({rate / 4:g} Hz)",
                )
            )
        if _in_range(wm, "duration_s", dur, 1e-3, DURATION_MAX_S, "s", problems):
            if f0 > 0 and dur < 2.0 / f0:
                problems.append(
                    wm(
                        "duration_s",
                        f"duration {dur:g} s too short: the chirp needs a "
                        f"full period of {f0:g} Hz first and time to sweep",
                    )
                )
    elif sig == "doublet":
        if pulse <= 0 or pulse > 30:
            problems.append(wm("pulse_s", f"pulse_s {pulse:g} outside (0, 30] s"))
        dur = 6.0 * pulse
    else:
        _in_range(wm, "duration_s", dur, 1e-3, DURATION_MAX_S, "s", problems)
    noise = float(tab.get("noise", 0.0))
    if not 0.0 <= noise <= 1.0:
        problems.append(wm("noise", f"noise {noise:g} outside 0…1 (fraction of the amplitude)"))
    if inp == "angle" and noise > 0 and amp <= limit < amp * (1 + 3 * noise):
        problems.append(
            wm(
                "noise",
                f"amplitude with 3σ of noise ({amp * (1 + 3 * noise):.1f}°) "
                f"exceeds the angle limit {limit:g}°",
            )
        )
    noise_hz = float(tab.get("noise_hz", 1.0))
    if not 0.05 <= noise_hz <= rate / 2:
        problems.append(wm("noise_hz", f"noise_hz {noise_hz:g} outside 0.05 Hz…Nyquist"))
    fade = float(tab.get("fade_s", 0.0))
    _in_range(
        wm, "fade_s", fade, 0.0, dur / 2.0 if dur > 0 else 0.0, "s (half the signal)", problems
    )
    start = tab.get("start_s")
    if start is not None:
        _in_range(wm, "start_s", float(start), 0.0, START_MAX_S, "s", problems)
    use = tab.get("use", "estimation")
    if use not in USES:
        problems.append(wm("use", f"use must be estimation or validation, not '{use}'"))
    filt = tab.get("filter_hz")
    if filt is not None and not 0 < float(filt) < rate / 2:
        problems.append(wm("filter_hz", f"filter_hz {filt:g} must lie below Nyquist"))
    if len(problems) > n0:
        return None
    return Manoeuvre(
        name=name,
        axis=axis,
        input=inp,
        signal=sig,
        amplitude=amp,
        duration_s=dur,
        use=use,
        f_start_hz=f0,
        f_stop_hz=f1,
        pulse_s=pulse,
        noise=noise,
        noise_hz=noise_hz,
        fade_s=fade,
        start_s=float(start) if start is not None else None,
        filter_hz=float(filt) if filt is not None else None,
        group=str(tab.get("group", "")),
        point=str(tab.get("point", "")),
    )


def _check_groups(mission: Mission, raw, at, problems) -> None:
    """A group's manoeuvres follow each other in the file, excite one axis each, are rate
    references on the pilot path, and only its first may give ``start_s``."""
    seen: set[str] = set()
    for members in mission.flights():
        g = members[0].group
        if not g:
            continue

        def where(m: Manoeuvre, key: str, msg: str) -> None:
            idx = next(i for i, t in enumerate(raw) if t.get("name") == m.name)
            problems.append(at("manoeuvre", idx)(key, msg))

        if g in seen:
            where(members[0], "group", f"group '{g}' is split: its manoeuvres must follow "
                  "each other in the file")  # fmt: skip
        seen.add(g)
        axes: set[str] = set()
        for m in members:
            if mission.path != "pilot" or m.input != "rate":
                where(m, "group", "a group flies rate references with the sticks at once: "
                      'input = "rate" on path = "pilot"')  # fmt: skip
            if m.axis in axes:
                where(m, "axis", f"group '{g}' excites {m.axis} twice: one manoeuvre per axis")
            axes.add(m.axis)
            if m is not members[0] and m.start_s is not None:
                where(m, "start_s", f"group '{g}' starts with its first manoeuvre")


def _check_overlaps(mission: Mission, raw, at, problems) -> None:
    sched: list[tuple[Manoeuvre, float]] = []
    for m, start in mission.schedule():
        if m.group and sched and sched[-1][0].group == m.group and sched[-1][1] == start:
            # one flight: it lasts as long as the longest of the group
            if m.length_s > sched[-1][0].length_s:
                sched[-1] = (m, start)
            continue
        sched.append((m, start))
    for (a, sa), (b, sb) in zip(sched, sched[1:], strict=False):
        if sb < sa + a.length_s:
            idx = next(i for i, t in enumerate(raw) if t.get("name") == b.name)
            problems.append(
                at("manoeuvre", idx)(
                    "start_s",
                    f"manoeuvre '{b.name}' starts at {sb:g} s, before '{a.name}' "
                    f"ends at {sa + a.length_s:g} s (overlapping segments)",
                )
            )


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise MissionError(f"{p}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise MissionError(
            f"{p}:{line}: not UTF-8 text (byte 0x{raw[exc.start]:02x}); TOML files are UTF-8"
        ) from None
    return parse_mission(text, p)


def hover_mission(lines: list[str], name: str) -> Mission:
    """A mission of ``lines`` (its ``[mission]`` table, and ``[mission.params]``) without
    manoeuvres: a flight whose hover task is another tuner's (the file format needs a
    manoeuvre, so one is parsed and dropped)."""
    import dataclasses

    placeholder = ["[[manoeuvre]]", 'name = "none"', 'axis = "roll"', 'input = "rate"',
                   'signal = "chirp"', "amplitude = 1", "f_start_hz = 1", "duration_s = 5"]  # fmt: skip
    parsed = parse_mission("\n".join([*lines, *placeholder]) + "\n", Path(f"{name}.toml"))
    return dataclasses.replace(parsed, manoeuvres=())
