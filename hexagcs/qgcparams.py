"""Parameter files in QGroundControl's format, the one PX4 users load and save.

QGroundControl writes ``#`` header lines (``# Onboard parameters for Vehicle N``, then
optional ``# Stack:``, ``# Vehicle:``, ``# Version:`` …, and the column line
``# Vehicle-Id Component-Id Name Value Type``) followed by one tab-separated row per
parameter: system id, component id, name, value and the MAV_PARAM_TYPE number (9 for
REAL32, 6 for INT32). When it loads a file it refuses rows of another system id and skips
rows whose type differs from the vehicle's parameter, so both must be right. Floats are
written as the shortest decimal of the float32 the vehicle will store; saving is atomic.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from hexagcs.errors import FileFormatError
from hexagcs.paramfile import loads as paramfile_loads
from hexagcs.paramfile import read_text
from sitl.fileio import atomic_write_text
from sitl.params import MAX_NAME_LEN

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
# MAV_PARAM_TYPE numbers of the integer types (UINT8 … INT64) and the two float types.
_INTEGER_TYPES = {1, 2, 3, 4, 5, 6, 7, 8}
_FLOAT_TYPES = {9, 10}
COLUMNS = "# Vehicle-Id Component-Id Name Value Type"

_NAME = re.compile(r"[A-Za-z0-9_]+\Z")


class Row(NamedTuple):
    """One parameter row of a QGroundControl file."""

    sysid: int
    compid: int
    name: str
    value: float
    type: int


def _check_name(name: str) -> None:
    if not _NAME.match(name) or len(name) > MAX_NAME_LEN:
        raise ValueError(f"bad parameter name {name!r}")


def _format_value(value: float, ptype: int) -> str:
    if ptype in _INTEGER_TYPES:
        if value != int(value):
            raise ValueError(f"value {value:g} is not an integer (type {ptype})")
        return str(int(value))
    # The shortest decimal that gives the same float32 the vehicle stores: 0.3, not
    # 0.299999999999999989 (float64 at 18 decimals) or 0.300000011920928955.
    return np.format_float_positional(np.float32(value), unique=True, trim="-")


def dumps(
    params: Mapping[str, float],
    *,
    sysid: int = 1,
    compid: int = 1,
    types: Mapping[str, int] | None = None,
    header: Mapping[str, str] | None = None,
    comments: Iterable[str] = (),
) -> str:
    """Text of a QGroundControl parameter file, rows sorted by name.

    ``types`` gives a parameter's MAV_PARAM_TYPE (default REAL32); ``header`` the
    ``# Key: value`` lines QGroundControl writes (``Stack``, ``Vehicle``, ``Version``);
    ``comments`` further ``#`` lines before the column line.
    """
    types = types or {}
    lines = [f"# Onboard parameters for Vehicle {int(sysid)}", "#"]
    lines += [f"# {k}: {v}" for k, v in (header or {}).items()]
    lines += [f"# {c}".rstrip() for c in comments]
    if len(lines) > 2:
        lines.append("#")
    lines.append(COLUMNS)
    for name in sorted(params):
        _check_name(name)
        value = float(params[name])
        if not math.isfinite(value):
            raise ValueError(f"{name}: value {value} is not finite")
        ptype = int(types.get(name, MAV_PARAM_TYPE_REAL32))
        if ptype not in _INTEGER_TYPES | _FLOAT_TYPES:
            raise ValueError(f"{name}: unknown MAV_PARAM_TYPE {ptype}")
        lines.append(f"{sysid}\t{compid}\t{name}\t{_format_value(value, ptype)}\t{ptype}")
    return "\n".join(lines) + "\n"


def loads(text: str, source: str = "<text>") -> list[Row]:
    """Parse a QGroundControl parameter file into its rows (comments skipped).

    Raises
    ------
    FileFormatError
        ``source:LINE: reason`` for a row without five tab-separated fields, a bad id,
        name, value or type, or a name given twice for one component.
    """
    rows: list[Row] = []
    seen: dict[tuple[int, str], int] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        if raw.startswith("#") or not raw.strip():
            continue
        where = f"{source}:{lineno}"
        fields = raw.rstrip("\r\n").split("\t")
        if len(fields) != 5:
            raise FileFormatError(
                f"{where}: expected 5 tab-separated fields "
                f"(sysid compid name value type), got {len(fields)}"
            )
        sysid_t, compid_t, name, value_t, type_t = (f.strip() for f in fields)
        try:
            sysid, compid, ptype = int(sysid_t), int(compid_t), int(type_t)
        except ValueError:
            raise FileFormatError(f"{where}: ids and type must be integers") from None
        if ptype not in _INTEGER_TYPES | _FLOAT_TYPES:
            raise FileFormatError(f"{where}: unknown MAV_PARAM_TYPE {ptype} for {name}")
        if not _NAME.match(name) or len(name) > MAX_NAME_LEN:
            raise FileFormatError(f"{where}: bad parameter name {name!r}")
        try:
            value = float(value_t)
        except ValueError:
            raise FileFormatError(f"{where}: bad value {value_t!r} for {name}") from None
        if not math.isfinite(value):
            raise FileFormatError(f"{where}: value of {name} is not finite")
        if (compid, name) in seen:
            raise FileFormatError(
                f"{where}: {name} given twice (first at line {seen[(compid, name)]})"
            )
        seen[(compid, name)] = lineno
        rows.append(Row(sysid, compid, name, value, ptype))
    return rows


def load(path: str | Path) -> list[Row]:
    """Read a QGroundControl parameter file (see :func:`loads`)."""
    return loads(read_text(path), source=str(path))


def load_values(path: str | Path) -> dict[str, float]:
    """Name → value of a parameter file in QGroundControl's format (rows of tab-separated
    fields, as ``hexagcs tune --autopilot px4 --gains`` writes) or a ``.param`` file (as
    ``autotune`` writes ``gains.param``), whichever it is.

    Raises
    ------
    FileFormatError
        When the file cannot be read or a line is malformed in its format.
    """
    text = read_text(path)
    rows = [r for r in text.splitlines() if r.strip() and not r.startswith("#")]
    if rows and all("\t" in r.strip() for r in rows):
        return {r.name: r.value for r in loads(text, source=str(path))}
    return paramfile_loads(text, source=str(path))


def save(path: str | Path, params: Mapping[str, float], **kwargs) -> None:
    """Write ``params`` atomically; keyword arguments as for :func:`dumps`.

    Raises
    ------
    FileFormatError
        When the file cannot be written.
    """
    text = dumps(params, **kwargs)
    try:
        atomic_write_text(Path(path), text)
    except OSError as exc:
        raise FileFormatError(f"{path}: cannot write: {exc.strerror or exc}") from exc
