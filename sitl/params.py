"""Parameter declarations and the registry that collects them.

Every tunable number of the vehicle (gains, limits, rates, realism switches) is a
:class:`Param`, declared in the module that uses it, like ArduPilot's parameter tables.
:func:`registry` imports those modules and returns every declaration in a stable order:
the MAVLink parameter protocol serves that order and ``docs/parameters.md`` is made from it.

Values are SI inside (rad, rad/s, m, s) unless the units string says otherwise; angles
that users type in degrees (angle limits, excitation magnitudes) are declared in degrees,
as ArduPilot does, and converted where they are used.
"""

from __future__ import annotations

import importlib
import json
import math
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from sitl.fileio import atomic_write_text

MAX_NAME_LEN = 16

# Modules that declare parameters. Their order is the order of the MAVLink index.
_DECLARING_MODULES = (
    "sitl.model.airframe",
    "sitl.model.thruster",
    "sitl.model.aero",
    "sitl.sensors",
    "sitl.flight.attitude",
    "sitl.flight.throttle",
    "sitl.flight.altitude",
    "sitl.flight.modes",
    "sitl.flight.excitation",
    "sitl.dataflash.store",
    "sitl.imu",
    "sitl.flight.schedule",
)


@dataclass(frozen=True)
class Param:
    """One named parameter.

    Parameters
    ----------
    name : str
        MAVLink name, at most 16 characters, upper case.
    default : float
        Value on a fresh vehicle.
    min, max : float
        Closed range of accepted values.
    units : str
        Units of the value ("" for dimensionless); shown in metadata and docs.
    doc : str
        One-line description.
    integer : bool
        True for integer-valued parameters (enums, flags, counts); sent as INT32.
    values : dict
        Optional meaning of discrete values, e.g. ``{0: "off", 1: "on"}``.
    """

    name: str
    default: float
    min: float
    max: float
    units: str
    doc: str
    integer: bool = False
    values: Mapping[int, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (0 < len(self.name) <= MAX_NAME_LEN) or self.name.upper() != self.name:
            raise ValueError(f"bad parameter name {self.name!r}")
        if not (self.min <= self.default <= self.max):
            raise ValueError(
                f"{self.name}: default {self.default} outside [{self.min}, {self.max}]"
            )
        if self.integer and float(self.default) != int(self.default):
            raise ValueError(f"{self.name}: integer parameter with non-integer default")

    def check(self, value: float) -> str | None:
        """Return why ``value`` is refused, or None when it is acceptable."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"{self.name}: value must be a number"
        if not math.isfinite(value):
            return f"{self.name}: value must be finite"
        if self.integer and float(value) != int(value):
            return f"{self.name}: integer parameter, got {value:g}"
        if value < self.min or value > self.max:
            return (
                f"{self.name}: {value:g} outside [{self.min:g}, {self.max:g}] {self.units}".rstrip()
            )
        return None


def declare(*params: Param) -> tuple[Param, ...]:
    """Declare a module's parameters; returns them as a tuple (kept as ``PARAMS``)."""
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate parameter names in {names}")
    return tuple(params)


def registry() -> tuple[Param, ...]:
    """Every declared parameter, in MAVLink index order."""
    out: list[Param] = []
    seen: set[str] = set()
    for modname in _DECLARING_MODULES:
        module = importlib.import_module(modname)
        for p in module.PARAMS:
            if p.name in seen:
                raise ValueError(f"parameter {p.name} declared twice")
            seen.add(p.name)
            out.append(p)
    return tuple(out)


def defaults() -> dict[str, float]:
    """Name → default value for every parameter."""
    return {p.name: float(p.default) for p in registry()}


class ParamStore:
    """The live parameter values of one vehicle, with validation and persistence.

    ``set`` refuses unknown names and values the declaration does not accept;
    listeners are told of every accepted change. With a ``path``, accepted values are
    written atomically (temporary file, fsync, rename) so a crash mid-write keeps the
    previous set.
    """

    def __init__(self, path: Path | None = None, params: Iterable[Param] | None = None) -> None:
        self.decl: tuple[Param, ...] = tuple(params) if params is not None else registry()
        self.by_name: dict[str, Param] = {p.name: p for p in self.decl}
        self.index: dict[str, int] = {p.name: i for i, p in enumerate(self.decl)}
        self.values: dict[str, float] = {p.name: float(p.default) for p in self.decl}
        self.path = path
        self.load_error: str | None = None
        self._listeners: list = []
        self._vetoes: list = []
        if path is not None:
            self._load(path)

    def __len__(self) -> int:
        return len(self.decl)

    def __iter__(self) -> Iterator[str]:
        return iter(self.values)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def get(self, name: str, default: float | None = None) -> float | None:
        return self.values.get(name, default)

    def on_change(self, callback) -> None:
        """Call ``callback(name, value)`` after every accepted change."""
        self._listeners.append(callback)

    def add_veto(self, veto) -> None:
        """Ask ``veto(name, value, candidate)`` before every change that is in range.

        ``candidate`` is the whole parameter set as it would be after the change (after
        all the changes of one :meth:`update`); the veto returns why the change is
        refused, or None. The owner of the values (the vehicle) refuses this way what
        depends on its state or on other parameters.
        """
        self._vetoes.append(veto)

    def _vetoed(self, name: str, value: float, candidate: Mapping[str, float]) -> str | None:
        for veto in self._vetoes:
            reason = veto(name, float(value), candidate)
            if reason is not None:
                return reason
        return None

    def set(
        self,
        name: str,
        value: float,
        persist: bool = True,
        candidate: Mapping[str, float] | None = None,
    ) -> str | None:
        """Set one value; return None when accepted, else the reason it was refused."""
        p = self.by_name.get(name)
        if p is None:
            return f"unknown parameter {name!r}"
        reason = p.check(value)
        if reason is not None:
            return reason
        if self._vetoes:
            if candidate is None:
                candidate = {**self.values, name: float(value)}
            reason = self._vetoed(name, value, candidate)
            if reason is not None:
                return reason
        self.values[name] = float(value)
        if persist:
            self.save()
        for cb in self._listeners:
            cb(name, float(value))
        return None

    def update(self, values: Mapping[str, float]) -> dict[str, str]:
        """Set several values, saving once; returns name → reason for refused ones."""
        refused = {}
        candidate = dict(self.values)
        for name, value in values.items():
            p = self.by_name.get(name)
            if p is not None and p.check(value) is None:
                candidate[name] = float(value)
        for name, value in values.items():
            reason = self.set(name, value, persist=False, candidate=candidate)
            if reason is not None:
                refused[name] = reason
        self.save()
        return refused

    def save(self) -> None:
        """Write the values atomically to ``path`` (no-op without a path)."""
        if self.path is None:
            return
        atomic_write_text(self.path, json.dumps(self.values, indent=1, sort_keys=True) + "\n")

    def _load(self, path: Path) -> None:
        if not path.exists():
            return
        try:
            data = json.loads(path.read_text())
            if not isinstance(data, dict):
                raise ValueError("not a JSON object")
            loaded = {}
            for name, value in data.items():
                p = self.by_name.get(name)
                if p is None:
                    continue  # a parameter a newer or older version had; harmless
                reason = p.check(value)
                if reason is not None:
                    raise ValueError(reason)
                loaded[name] = float(value)
        except (OSError, ValueError) as exc:
            # Never half-load: keep defaults and move the bad file aside for inspection.
            self.load_error = f"parameter file {path.name} is corrupt ({exc}); defaults loaded"
            try:
                os.replace(path, path.with_suffix(path.suffix + ".corrupt"))
            except OSError:
                pass
            return
        self.values.update(loaded)
