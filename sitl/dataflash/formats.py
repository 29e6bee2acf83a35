"""The DataFlash format: record header, built-in message ids, format characters, units.

What every log shares and every reader relies on: the ``0xA3 0x95 <id>`` header, the ids
of the built-in messages (FMT, PARM, MSG, MODE, UNIT, MULT, FMTU), the field format
characters with their struct codes, numpy dtypes and scales, the UNIT and MULT tables, and
the rules a message definition must follow (:func:`normalise_fields`).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import Any

import numpy as np

HEAD1 = 0xA3
HEAD2 = 0x95

FMT_ID = 128
FMT_LENGTH = 89

# Ids of the messages every log has. User messages take the free ids around them.
BUILTIN_IDS = {
    "FMT": 128,
    "PARM": 129,
    "MSG": 130,
    "MODE": 131,
    "UNIT": 132,
    "MULT": 133,
    "FMTU": 134,
}

MAX_FIELDS = 16  # the FMT format field and the FMTU id fields are 16 characters
MAX_LABELS_LEN = 64
MAX_RECORD_LEN = 255  # FMT stores the record length in one byte

# Format character -> (struct code, numpy dtype, scale applied when writing, kind).
# The scales are the ones pymavlink's DFReader divides out again on reading. 'M' is a
# flight-mode number stored as uint8 by ArduPilot (pymavlink reads it as int8, which is
# the same for every mode number below 128). 'a' is an array of 32 int16.
FORMATS: dict[str, tuple[str, Any, float | None, str]] = {
    "b": ("b", np.dtype("i1"), None, "int"),
    "B": ("B", np.dtype("u1"), None, "int"),
    "h": ("h", np.dtype("<i2"), None, "int"),
    "H": ("H", np.dtype("<u2"), None, "int"),
    "i": ("i", np.dtype("<i4"), None, "int"),
    "I": ("I", np.dtype("<u4"), None, "int"),
    "q": ("q", np.dtype("<i8"), None, "int"),
    "Q": ("Q", np.dtype("<u8"), None, "int"),
    "M": ("B", np.dtype("u1"), None, "int"),
    "f": ("f", np.dtype("<f4"), None, "float"),
    "d": ("d", np.dtype("<f8"), None, "float"),
    "g": ("e", np.dtype("<f2"), None, "float"),
    "c": ("h", np.dtype("<i2"), 100.0, "int"),
    "C": ("H", np.dtype("<u2"), 100.0, "int"),
    "e": ("i", np.dtype("<i4"), 100.0, "int"),
    "E": ("I", np.dtype("<u4"), 100.0, "int"),
    "L": ("i", np.dtype("<i4"), 1e7, "int"),
    "n": ("4s", np.dtype("S4"), None, "str"),
    "N": ("16s", np.dtype("S16"), None, "str"),
    "Z": ("64s", np.dtype("S64"), None, "str"),
    "a": ("64s", np.dtype(("<i2", (32,))), None, "array"),
}
FORMAT_CHARS = "".join(FORMATS)

# Multiplier id each scaled format implies: ArduPilot's multipliers describe the stored
# integer, so hundredths are 'B' (1e-2) and latitude/longitude 'G' (1e-7).
SCALED_MULT = {"c": "B", "C": "B", "e": "B", "E": "B", "L": "G"}

#: Unit ids written to every log's UNIT table, with ArduPilot's meanings for the ids it
#: defines ('N' Newton and 't' N.m are used here for thrust and torque).
UNITS: dict[str, str] = {
    "-": "",
    "?": "UNKNOWN",
    "A": "A",
    "a": "Ah",
    "d": "deg",
    "b": "B",
    "B": "B/s",
    "k": "deg/s",
    "D": "deglatitude",
    "e": "deg/s/s",
    "E": "rad/s",
    "G": "Gauss",
    "h": "degheading",
    "i": "A.s",
    "J": "W.s",
    "l": "l",
    "L": "rad/s/s",
    "m": "m",
    "n": "m/s",
    "N": "N",
    "o": "m/s/s",
    "O": "degC",
    "%": "%",
    "S": "satellites",
    "s": "s",
    "t": "N.m",
    "q": "rpm",
    "r": "rad",
    "U": "deglongitude",
    "u": "ppm",
    "v": "V",
    "P": "Pa",
    "w": "Ohm",
    "W": "Watt",
    "X": "W.h",
    "y": "l/s",
    "Y": "us",
    "z": "Hz",
    "#": "instance",
}

#: Multiplier ids written to every log's MULT table (ArduPilot's): the stored value times
#: the multiplier is the value in the unit. '-' marks strings and fields without one.
MULTS: dict[str, float] = {
    "-": 0.0,
    "?": 1.0,
    "2": 1e2,
    "1": 1e1,
    "0": 1.0,
    "A": 1e-1,
    "B": 1e-2,
    "C": 1e-3,
    "D": 1e-4,
    "E": 1e-5,
    "F": 1e-6,
    "G": 1e-7,
    "I": 1e-9,
    "!": 3.6,
    "/": 3600.0,
}

Field = tuple[str, str] | tuple[str, str, str] | tuple[str, str, str, str]

TIME_FIELD = ("TimeUS", "Q", "s", "F")

# pymavlink's record-by-record parser takes an FMTU's first column (TimeUS) as the id of
# the message it describes; an FMTU stamped with a time below 256 µs would be applied to
# the wrong message or make the reader fail. Metadata records are therefore stamped at
# least this late; data records keep their own times.
MIN_META_TIME_US = 256

NAME_RE = re.compile(r"^[A-Za-z0-9_]{1,4}$")
LABEL_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def normalise_fields(name: str, fields: Iterable[Field]) -> list[tuple[str, str, str, str]]:
    """Check a message definition and complete it: ``(label, format, unit, mult)`` per
    field, ``TimeUS`` first; raises ValueError naming the field at fault."""
    out = []
    for f in fields:
        if not 2 <= len(f) <= 4:
            raise ValueError(f"{name}: field {f!r} must be (label, format[, unit[, mult]])")
        label, c = f[0], f[1]
        unit = f[2] if len(f) > 2 else "-"
        mult = f[3] if len(f) > 3 else SCALED_MULT.get(c, "-")
        if not isinstance(label, str) or not LABEL_RE.match(label):
            raise ValueError(f"{name}: bad label {label!r}")
        if not isinstance(c, str) or len(c) != 1 or c not in FORMATS:
            raise ValueError(f"{name}.{label}: unknown format character {c!r}")
        if unit not in UNITS:
            raise ValueError(f"{name}.{label}: unknown unit id {unit!r}")
        if mult not in MULTS:
            raise ValueError(f"{name}.{label}: unknown multiplier id {mult!r}")
        if c in SCALED_MULT and mult not in (SCALED_MULT[c], "-"):
            # Readers already divide the format's scale out; any other multiplier would
            # tell unit-aware tools a different scale than the one stored.
            raise ValueError(f"{name}.{label}: format {c!r} needs multiplier {SCALED_MULT[c]!r}")
        out.append((label, c, unit, mult))
    if not out or out[0][0] != "TimeUS":
        out.insert(0, TIME_FIELD)
    elif out[0][1] != "Q":
        raise ValueError(f"{name}: TimeUS must have format 'Q'")
    labels = [f[0] for f in out]
    if len(set(labels)) != len(labels):
        raise ValueError(f"{name}: duplicate labels in {labels}")
    if len(out) > MAX_FIELDS:
        raise ValueError(f"{name}: {len(out)} fields, at most {MAX_FIELDS}")
    if len(",".join(labels)) > MAX_LABELS_LEN:
        raise ValueError(f"{name}: labels longer than {MAX_LABELS_LEN} characters")
    return out
