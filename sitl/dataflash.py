"""Onboard log in ArduPilot's DataFlash ``.bin`` format.

A log is a plain sequence of records, each ``0xA3 0x95 <message id>`` followed by the
message's fields packed little-endian without padding. The log describes itself: an FMT
record gives each message's id, length, name, field format characters and labels before
the first record of that message; FMTU records give each field's unit and multiplier ids,
resolved through the UNIT and MULT tables written at the start. PARM, MSG and MODE carry
parameters, text messages and flight-mode changes. Anything that reads ArduPilot logs
(pymavlink's ``DFReader``, ``mavlogdump.py``, MAVExplorer, Mission Planner) reads these.

:class:`DataFlashWriter` writes one log, record by record (:meth:`~DataFlashWriter.write`)
or a block of records at once from numpy columns (:meth:`~DataFlashWriter.write_many`),
buffering in memory and handing whole records to the operating system on
:meth:`~DataFlashWriter.flush`, so a crash of the process loses only what was not yet
flushed and never leaves a half-described log. :class:`LogStore` keeps a directory of
numbered logs like ArduPilot's ``logs/`` (``00000001.BIN``..., ``LASTLOG.TXT``).
:func:`read_log` reads a log back through pymavlink, for tests and tools.

Values are given to the writer in physical units: a field with a scaled format character
(``c``/``C``/``e``/``E`` hundredths, ``L`` 1e-7 degrees) takes the physical value and the
writer stores the rounded scaled integer, which is what readers divide back out.
"""

from __future__ import annotations

import io
import os
import re
import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from sitl.params import Param, atomic_write_text, declare

PARAMS = declare(
    Param(
        "LOG_BACKEND_TYPE",
        1,
        0,
        1,
        "",
        "Onboard log backend: 0 no log, 1 .bin files in the log directory",
        integer=True,
        values={0: "none", 1: "file"},
    ),
    Param(
        "LOG_DISARMED",
        0,
        0,
        1,
        "",
        "Log while disarmed too (1), or only from arming to disarming (0)",
        integer=True,
        values={0: "disabled", 1: "enabled"},
    ),
    Param(
        "LOG_FILE_MAX",
        50,
        2,
        500,
        "",
        "Most log files kept; the oldest are deleted when a new log starts",
        integer=True,
    ),
    Param(
        "LOG_RATE_DIV",
        1,
        1,
        100,
        "",
        "Write high-rate data records on every Nth control tick",
        integer=True,
    ),
)

HEAD1 = 0xA3
HEAD2 = 0x95

FMT_ID = 128
FMT_LENGTH = 89

# Ids of the messages every log has. User messages take the free ids around them.
_BUILTIN_IDS = {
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
_FORMATS: dict[str, tuple[str, Any, float | None, str]] = {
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
FORMAT_CHARS = "".join(_FORMATS)

# Multiplier id each scaled format implies: ArduPilot's multipliers describe the stored
# integer, so hundredths are 'B' (1e-2) and latitude/longitude 'G' (1e-7).
_SCALED_MULT = {"c": "B", "C": "B", "e": "B", "E": "B", "L": "G"}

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

_TIME_FIELD = ("TimeUS", "Q", "s", "F")

# pymavlink's record-by-record parser takes an FMTU's first column (TimeUS) as the id of
# the message it describes; an FMTU stamped with a time below 256 µs would be applied to
# the wrong message or make the reader fail. Metadata records are therefore stamped at
# least this late; data records keep their own times.
_MIN_META_TIME_US = 256

_NAME_RE = re.compile(r"^[A-Za-z0-9_]{1,4}$")
_LABEL_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class _Message:
    """Layout and packers of one message type (internal)."""

    def __init__(self, msg_id: int, name: str, fields: Sequence[tuple[str, str, str, str]]):
        self.id = msg_id
        self.name = name
        self.labels = tuple(f[0] for f in fields)
        self.format = "".join(f[1] for f in fields)
        self.units = "".join(f[2] for f in fields)
        self.mults = "".join(f[3] for f in fields)
        self.header = bytes((HEAD1, HEAD2, msg_id))
        self.struct = struct.Struct("<3s" + "".join(_FORMATS[c][0] for c in self.format))
        self.length = self.struct.size
        self.dtype = np.dtype(
            [("hdr", "u1", (3,))] + [(f"f{i}", _FORMATS[c][1]) for i, c in enumerate(self.format)]
        )
        assert self.dtype.itemsize == self.length
        # Fields that need converting before struct packing: scaled integers, text, arrays.
        self.conv = [
            (i, _converter(c, label))
            for i, (label, c) in enumerate(zip(self.labels, self.format, strict=True))
            if _FORMATS[c][2] is not None or _FORMATS[c][3] in ("str", "array")
        ]
        self.described = False

    def spec(self) -> tuple:
        return (self.labels, self.format, self.units, self.mults)

    def pack(self, values: Sequence[Any]) -> bytes:
        """Pack one record, header included, converting values as :meth:`write_many` does."""
        packed = values
        try:
            if self.conv:
                packed = list(values)
                for i, conv in self.conv:
                    packed[i] = conv(packed[i])
            return self.struct.pack(self.header, *packed)
        except (struct.error, TypeError, OverflowError, ValueError, IndexError):
            # Slow path for ints given as floats, numpy scalars, wrong arity or bad ranges:
            # convert every field and report the offending one by name.
            return self.struct.pack(self.header, *self.convert_all(values))

    def convert_all(self, values: Sequence[Any]) -> list:
        if len(values) != len(self.format):
            raise ValueError(
                f"{self.name}: {len(values)} values for {len(self.format)} fields {self.labels}"
            )
        return [
            _converter(c, label)(v)
            for label, c, v in zip(self.labels, self.format, values, strict=True)
        ]


def _int_range(dtype: np.dtype) -> tuple[int, int]:
    info = np.iinfo(dtype.base if dtype.subdtype else dtype)
    return int(info.min), int(info.max)


def _converter(c: str, label: str) -> Callable[[Any], Any]:
    """Return the function turning one physical value into what struct packs for ``c``."""
    code, dtype, scale, kind = _FORMATS[c]
    if kind == "float":
        return float
    if kind == "str":

        def conv_str(v: Any) -> bytes:
            return v if isinstance(v, bytes) else str(v).encode("utf-8")

        return conv_str
    lo, hi = _int_range(dtype)
    if kind == "array":

        def conv_array(v: Any) -> bytes:
            a = np.asarray(v)
            if a.shape != (32,):
                raise ValueError(f"{label}: format 'a' takes 32 values, got shape {a.shape}")
            return _to_int_array(a, lo, hi, None, label).astype("<i2").tobytes()

        return conv_array

    def conv_int(v: Any) -> int:
        if scale is None and isinstance(v, int | np.integer) and not isinstance(v, bool):
            x = int(v)
        else:
            f = float(v)
            if scale is not None:
                f *= scale
            if f != f or f in (float("inf"), float("-inf")):
                raise ValueError(f"{label}: cannot store {v!r} in integer format {c!r}")
            # round() on a float rounds half to even, as np.rint does in write_many.
            x = round(f)
        if not lo <= x <= hi:
            raise ValueError(f"{label}: {v!r} out of range for format {c!r}")
        return x

    return conv_int


def _to_int_array(a: np.ndarray, lo: int, hi: int, scale: float | None, label: str) -> np.ndarray:
    """Vectorised counterpart of the integer converter: scale, round, range-check."""
    if scale is None and a.dtype.kind in "iub":
        if a.size and a.dtype.kind != "b":
            if int(a.min()) < lo or int(a.max()) > hi:
                raise ValueError(f"{label}: values out of range [{lo}, {hi}]")
        return a
    f = np.asarray(a, dtype=np.float64)
    if scale is not None:
        f = f * scale
    f = np.rint(f)
    if f.size:
        fmin, fmax = f.min(), f.max()
        if not (np.isfinite(fmin) and np.isfinite(fmax)):
            raise ValueError(f"{label}: non-finite values cannot be stored as integers")
        if fmin < lo or fmax > hi:
            raise ValueError(f"{label}: values out of range [{lo}, {hi}]")
    return f


def _column(c: str, col: Any, label: str, n: int) -> np.ndarray:
    """Convert one column for assignment into the structured record array."""
    code, dtype, scale, kind = _FORMATS[c]
    a = np.asarray(col)
    if kind == "array":
        if a.shape != (n, 32):
            raise ValueError(f"{label}: format 'a' column must have shape ({n}, 32)")
    elif a.shape != (n,):
        raise ValueError(f"{label}: column of shape {a.shape}, expected ({n},)")
    if kind == "float":
        return a
    if kind == "str":
        if a.dtype.kind == "U":
            return np.char.encode(a, "utf-8")
        if a.dtype.kind == "S":
            return a
        return np.array([_converter(c, label)(v) for v in a.tolist()], dtype=dtype)
    lo, hi = _int_range(dtype)
    return _to_int_array(a, lo, hi, scale, label)


def _normalise_fields(name: str, fields: Iterable[Field]) -> list[tuple[str, str, str, str]]:
    out = []
    for f in fields:
        if not 2 <= len(f) <= 4:
            raise ValueError(f"{name}: field {f!r} must be (label, format[, unit[, mult]])")
        label, c = f[0], f[1]
        unit = f[2] if len(f) > 2 else "-"
        mult = f[3] if len(f) > 3 else _SCALED_MULT.get(c, "-")
        if not isinstance(label, str) or not _LABEL_RE.match(label):
            raise ValueError(f"{name}: bad label {label!r}")
        if not isinstance(c, str) or len(c) != 1 or c not in _FORMATS:
            raise ValueError(f"{name}.{label}: unknown format character {c!r}")
        if unit not in UNITS:
            raise ValueError(f"{name}.{label}: unknown unit id {unit!r}")
        if mult not in MULTS:
            raise ValueError(f"{name}.{label}: unknown multiplier id {mult!r}")
        if c in _SCALED_MULT and mult not in (_SCALED_MULT[c], "-"):
            # Readers already divide the format's scale out; any other multiplier would
            # tell unit-aware tools a different scale than the one stored.
            raise ValueError(f"{name}.{label}: format {c!r} needs multiplier {_SCALED_MULT[c]!r}")
        out.append((label, c, unit, mult))
    if not out or out[0][0] != "TimeUS":
        out.insert(0, _TIME_FIELD)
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


class DataFlashWriter:
    """Writer of one DataFlash ``.bin`` log.

    Records are buffered in memory and handed to the operating system when the buffer
    reaches ``flush_bytes`` or on :meth:`flush`. Only whole records are ever buffered
    and every FMT/FMTU precedes the records it describes in the same byte stream, so
    any prefix of the file that reached the OS is a valid log: a crash of the process
    loses at most the records written since the last flush.

    Parameters
    ----------
    target : str, os.PathLike or binary file
        Path of the file to create (truncated if it exists), or an open binary file
        object (not closed by :meth:`close` unless ``close_target``).
    flush_bytes : int
        Buffer size that triggers a write to the OS without waiting for :meth:`flush`.
    time_us : int
        Time stamp (µs) of the UNIT/MULT/FMTU records written at the start.
    close_target : bool
        With a file object as ``target``, whether :meth:`close` closes it.

    Examples
    --------
    >>> w = DataFlashWriter(io.BytesIO())
    >>> w.define("ATT", [("Roll", "f", "r", "0"), ("Pitch", "f", "r", "0")])
    1
    >>> w.write("ATT", 1000, 0.1, -0.2)
    """

    def __init__(
        self,
        target: str | os.PathLike | BinaryIO,
        *,
        flush_bytes: int = 1 << 16,
        time_us: int = 0,
        close_target: bool = False,
    ) -> None:
        if isinstance(target, str | os.PathLike):
            self.path: Path | None = Path(target)
            # Unbuffered: the only buffer is ours, so flush() has nothing hidden behind it.
            self._fh: Any = open(self.path, "wb", buffering=0)
            self._owns = True
        else:
            self.path = None
            self._fh = target
            self._owns = close_target
        self._raw = isinstance(self._fh, io.RawIOBase)
        self.flush_bytes = int(flush_bytes)
        self._buf = bytearray()
        self._msgs: dict[str, _Message] = {}
        self._by_id: dict[int, _Message] = {}
        self._next_id = 1
        self.bytes_written = 0
        self.closed = False
        self._start_time = max(int(time_us), _MIN_META_TIME_US)
        self._define_builtins()

    # -- definitions ---------------------------------------------------------------

    def _define_builtins(self) -> None:
        fmt = _Message(
            FMT_ID,
            "FMT",
            [
                ("Type", "B", "-", "-"),
                ("Length", "B", "b", "0"),
                ("Name", "n", "-", "-"),
                ("Format", "N", "-", "-"),
                ("Columns", "Z", "-", "-"),
            ],
        )
        assert fmt.length == FMT_LENGTH
        self._register(fmt)
        t = _TIME_FIELD
        builtins = {
            "UNIT": [t, ("Id", "b", "-", "-"), ("Label", "Z", "-", "-")],
            "MULT": [t, ("Id", "b", "-", "-"), ("Mult", "d", "-", "-")],
            "FMTU": [
                t,
                ("FmtType", "B", "-", "-"),
                ("UnitIds", "N", "-", "-"),
                ("MultIds", "N", "-", "-"),
            ],
            "PARM": [t, ("Name", "N", "-", "-"), ("Value", "f", "-", "-")],
            "MSG": [t, ("Message", "Z", "-", "-")],
            "MODE": [
                t,
                ("Mode", "M", "-", "-"),
                ("ModeNum", "B", "-", "-"),
                ("Rsn", "B", "-", "-"),
            ],
        }
        for name, fields in builtins.items():
            self._register(_Message(_BUILTIN_IDS[name], name, fields))
        # FMT for FMT first, as ArduPilot does, then the tables FMTU records refer to, so a
        # reader that resolves units record by record has them before the first FMTU.
        self._describe(fmt, None)
        for name in ("UNIT", "MULT", "FMTU"):
            self._describe(self._msgs[name], None)
        t0 = self._start_time
        unit, mult = self._msgs["UNIT"], self._msgs["MULT"]
        for uid, label in UNITS.items():
            self._buf += unit.pack((t0, ord(uid), label))
        for mid, value in MULTS.items():
            self._buf += mult.pack((t0, ord(mid), value))
        for name in ("UNIT", "MULT", "FMTU"):
            self._write_fmtu(self._msgs[name], t0)

    def _register(self, msg: _Message) -> None:
        self._msgs[msg.name] = msg
        self._by_id[msg.id] = msg

    def _allocate_id(self) -> int:
        while self._next_id in self._by_id or self._next_id == FMT_ID:
            self._next_id += 1
        if self._next_id > 255:
            raise ValueError("no free message ids left (at most 248 user messages)")
        return self._next_id

    def define(self, name: str, fields: Iterable[Field]) -> int:
        """Define a message type; returns its id.

        Parameters
        ----------
        name : str
            Message name, 1 to 4 characters (letters, digits, underscore).
        fields : sequence of tuple
            ``(label, format_char, unit_id, mult_id)`` per field; unit and multiplier ids
            default to ``'-'`` (the multiplier of a scaled format defaults to its scale).
            The first field is ``TimeUS`` (format ``'Q'``, µs); it is added when absent.
            At most 16 fields, labels at most 64 characters joined with commas.

        Returns
        -------
        int
            The message id used in the record headers.

        Raises
        ------
        ValueError
            For a bad name, field, unit or multiplier id, or a name already defined
            differently.
        """
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise ValueError(f"bad message name {name!r} (1-4 letters, digits, underscore)")
        norm = _normalise_fields(name, fields)
        old = self._msgs.get(name)
        if old is not None:
            probe = (
                tuple(f[0] for f in norm),
                "".join(f[1] for f in norm),
                "".join(f[2] for f in norm),
                "".join(f[3] for f in norm),
            )
            if old.spec() != probe:
                raise ValueError(f"message {name} already defined differently")
            return old.id
        msg = _Message(self._allocate_id(), name, norm)
        if msg.length > MAX_RECORD_LEN:
            raise ValueError(f"{name}: record of {msg.length} bytes, at most {MAX_RECORD_LEN}")
        self._register(msg)
        return msg.id

    def message_names(self) -> list[str]:
        """Names of the defined messages, built-in ones included."""
        return list(self._msgs)

    def fields(self, name: str) -> tuple[str, ...]:
        """Labels of message ``name`` in record order (``TimeUS`` first)."""
        return self._msg(name).labels

    def _msg(self, name: str) -> _Message:
        try:
            return self._msgs[name]
        except KeyError:
            raise KeyError(f"message {name!r} is not defined") from None

    def _describe(self, msg: _Message, time_us: int | None) -> None:
        """Buffer the FMT (and FMTU, given a time) of ``msg`` ahead of its first record."""
        fmt = self._msgs["FMT"]
        self._buf += fmt.pack((msg.id, msg.length, msg.name, msg.format, ",".join(msg.labels)))
        msg.described = True
        if time_us is not None:
            self._write_fmtu(msg, time_us)

    def _write_fmtu(self, msg: _Message, time_us: int) -> None:
        fmtu = self._msgs["FMTU"]
        t = max(int(time_us), _MIN_META_TIME_US)
        self._buf += fmtu.pack((t, msg.id, msg.units, msg.mults))

    # -- records -------------------------------------------------------------------

    def write(self, name: str, *values: Any) -> None:
        """Write one record of message ``name``.

        Parameters
        ----------
        name : str
            A defined (or built-in) message.
        *values
            One value per field, ``TimeUS`` first, in physical units: scaled formats
            are multiplied by their scale and rounded (half to even); integer fields
            given floats are rounded the same way; text is UTF-8 and cut to the field.

        Raises
        ------
        KeyError
            If ``name`` is not defined.
        ValueError
            For a wrong number of values or a value the field cannot hold.
        """
        self._check_open()
        msg = self._msg(name)
        if not msg.described:
            self._describe(msg, values[0] if values else 0)
        self._buf += msg.pack(values)
        if len(self._buf) >= self.flush_bytes:
            self._drain()

    def write_many(self, name: str, columns: Sequence[Any] | Mapping[str, Any]) -> int:
        """Write a block of records of message ``name`` from columns.

        The output is byte for byte what the same records written one by one with
        :meth:`write` give.

        Parameters
        ----------
        name : str
            A defined message.
        columns : sequence of array_like, or mapping label -> array_like
            One column per field in field order (``TimeUS`` first), or by label; all of
            the same length (format ``'a'``: shape ``(n, 32)``).

        Returns
        -------
        int
            Number of records written.
        """
        self._check_open()
        msg = self._msg(name)
        if isinstance(columns, Mapping):
            missing = [label for label in msg.labels if label not in columns]
            extra = [k for k in columns if k not in msg.labels]
            if missing or extra:
                raise ValueError(f"{name}: missing columns {missing}, unknown columns {extra}")
            cols = [columns[label] for label in msg.labels]
        else:
            cols = list(columns)
            if len(cols) != len(msg.format):
                raise ValueError(
                    f"{name}: {len(cols)} columns for {len(msg.format)} fields {msg.labels}"
                )
        n = len(cols[0])
        if n == 0:
            return 0
        rec = np.empty(n, dtype=msg.dtype)
        rec["hdr"] = np.frombuffer(msg.header, dtype=np.uint8)
        for i, (label, c, col) in enumerate(zip(msg.labels, msg.format, cols, strict=True)):
            rec[f"f{i}"] = _column(c, col, label, n)
        if not msg.described:
            self._describe(msg, int(rec["f0"][0]))
        data = rec.view(np.uint8)
        if len(self._buf) + data.nbytes >= self.flush_bytes:
            # Large blocks go straight to the file after what is buffered, saving a copy.
            self._drain()
            self._write_out(data)
        else:
            self._buf += memoryview(data)  # not `+= ndarray`: numpy would broadcast-add
        return n

    def write_params(self, params: Mapping[str, float], time_us: int = 0) -> None:
        """Write one PARM record per parameter (name at most 16 characters, float32 value)."""
        for pname, value in params.items():
            self.write("PARM", time_us, pname, float(value))

    def write_message(self, time_us: int, text: str) -> None:
        """Write a MSG text record (at most 64 bytes of UTF-8 are kept)."""
        self.write("MSG", time_us, text)

    def write_mode(self, time_us: int, mode_num: int, reason: int = 0) -> None:
        """Write a MODE record: flight-mode number (as Mode and ModeNum) and reason code."""
        self.write("MODE", time_us, mode_num, mode_num, reason)

    # -- output --------------------------------------------------------------------

    def _check_open(self) -> None:
        if self.closed:
            raise ValueError("log is closed")

    def _write_out(self, data: Any) -> None:
        view = memoryview(data).cast("B")
        total = view.nbytes
        if self._raw:
            # Raw files may accept part of a write; loop so no record is left behind.
            while view.nbytes:
                n = self._fh.write(view)
                if n is None:  # non-blocking file not ready; keep trying
                    continue
                view = view[n:]
        else:
            self._fh.write(view)
        self.bytes_written += total

    def _drain(self) -> None:
        if self._buf:
            self._write_out(self._buf)
            self._buf = bytearray()

    def flush(self, fsync: bool = False) -> None:
        """Hand every buffered record to the operating system.

        Parameters
        ----------
        fsync : bool
            Also ask the OS to put the file on disk (survives a power cut, costs time).
        """
        self._check_open()
        self._drain()
        self._fh.flush()
        if fsync:
            self._fsync()

    def _fsync(self) -> None:
        try:
            os.fsync(self._fh.fileno())
        except (AttributeError, OSError, io.UnsupportedOperation):
            pass  # in-memory or special files have nothing to sync

    @property
    def size(self) -> int:
        """Bytes of log so far, buffered ones included."""
        return self.bytes_written + len(self._buf)

    def close(self) -> None:
        """Flush, sync to disk and close the file (idempotent)."""
        if self.closed:
            return
        try:
            self._drain()
            self._fh.flush()
            self._fsync()
        finally:
            self.closed = True
            if self._owns:
                self._fh.close()

    def __enter__(self) -> DataFlashWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- log directory -------------------------------------------------------------------

LOG_NAME_RE = re.compile(r"^(\d{8})\.BIN$")
LASTLOG = "LASTLOG.TXT"
MAX_LOG_ID = 65535  # MAVLink LOG_ENTRY ids are uint16; numbering wraps to 1 after this


class LogStore:
    """A directory of numbered logs, like ArduPilot's ``logs/``.

    Logs are ``00000001.BIN``, ``00000002.BIN``, ... and ``LASTLOG.TXT`` holds the number
    of the latest one, so numbering carries on across restarts and after logs are
    deleted. Starting a log deletes the oldest ones beyond ``max_files``.

    Parameters
    ----------
    directory : str or os.PathLike
        Where the logs live (created when needed), e.g. ``<vehicle dir>/logs``.
    max_files : int
        Most logs kept, the new one included (parameter ``LOG_FILE_MAX``).
    """

    def __init__(self, directory: str | os.PathLike, max_files: int = 50) -> None:
        self.directory = Path(directory)
        self.max_files = int(max_files)
        self._current: DataFlashWriter | None = None

    def path(self, log_id: int) -> Path:
        """Path of log ``log_id`` (whether or not it exists)."""
        return self.directory / f"{int(log_id):08d}.BIN"

    def ids(self) -> list[int]:
        """Numbers of the logs present, ascending."""
        if not self.directory.is_dir():
            return []
        out = []
        for entry in os.scandir(self.directory):
            m = LOG_NAME_RE.match(entry.name)
            if m and entry.is_file():
                out.append(int(m.group(1)))
        return sorted(out)

    def last_log_num(self) -> int:
        """Number of the latest log (0 when none was ever started here)."""
        try:
            text = (self.directory / LASTLOG).read_text().strip()
            n = int(text)
            if 1 <= n <= MAX_LOG_ID:
                return n
        except (OSError, ValueError):
            pass
        # Missing or damaged LASTLOG.TXT: carry on after the highest log present.
        ids = self.ids()
        return ids[-1] if ids else 0

    def list(self) -> list[tuple[int, int, float]]:
        """``(id, size in bytes, modification time)`` of every log, by ascending id."""
        out = []
        for log_id in self.ids():
            try:
                st = self.path(log_id).stat()
            except OSError:
                continue  # deleted meanwhile
            out.append((log_id, st.st_size, st.st_mtime))
        return out

    def _age_key(self, log_id: int, newest: int) -> int:
        # Order ids oldest first when numbering has wrapped: newest + 1 is the oldest.
        return (log_id - newest - 1) % MAX_LOG_ID

    def start_log(self, time_us: int = 0, flush_bytes: int = 1 << 16) -> DataFlashWriter:
        """Start the next numbered log and return its writer.

        Closes the log this store started before if it is still open, deletes the oldest
        logs so that at most ``max_files`` remain with the new one, records the new number
        in ``LASTLOG.TXT`` and creates the file.
        """
        if self._current is not None and not self._current.closed:
            self._current.close()
        self.directory.mkdir(parents=True, exist_ok=True)
        last = self.last_log_num()
        new = last + 1 if last < MAX_LOG_ID else 1
        others = [i for i in self.ids() if i != new]
        others.sort(key=lambda i: self._age_key(i, last))
        excess = len(others) - (self.max_files - 1)
        for log_id in others[: max(excess, 0)]:
            try:
                self.path(log_id).unlink()
            except FileNotFoundError:
                pass
        # The number is recorded before the file exists, so a crash in between skips a
        # number rather than reusing one.
        atomic_write_text(self.directory / LASTLOG, f"{new}\r\n")
        self._current = DataFlashWriter(self.path(new), flush_bytes=flush_bytes, time_us=time_us)
        return self._current

    @property
    def current(self) -> DataFlashWriter | None:
        """The writer of the log being written, if one is open."""
        if self._current is not None and self._current.closed:
            self._current = None
        return self._current

    def read(self, log_id: int, offset: int, count: int) -> bytes:
        """Up to ``count`` bytes of log ``log_id`` from ``offset`` (empty past the end)."""
        with open(self.path(log_id), "rb") as fh:
            fh.seek(offset)
            return fh.read(count)

    def erase_all(self) -> None:
        """Delete every log and ``LASTLOG.TXT``; numbering restarts at 1.

        Raises
        ------
        RuntimeError
            While a log started by this store is still being written.
        """
        if self.current is not None:
            raise RuntimeError("cannot erase logs while a log is being written")
        for log_id in self.ids():
            try:
                self.path(log_id).unlink()
            except FileNotFoundError:
                pass
        try:
            (self.directory / LASTLOG).unlink()
        except FileNotFoundError:
            pass


# -- reading back --------------------------------------------------------------------


def _open_reader(path: str | os.PathLike):
    from pymavlink import DFReader

    if os.path.getsize(path) == 0:
        return None  # pymavlink cannot map an empty file
    return DFReader.DFReader_binary(os.fspath(path), zero_time_base=True)


def read_log(path: str | os.PathLike) -> dict[str, dict[str, np.ndarray]]:
    """Read a ``.bin`` log with pymavlink's ``DFReader_binary``.

    Parameters
    ----------
    path : str or os.PathLike
        The log file.

    Returns
    -------
    dict
        Message name -> label -> array of that field over the records, in file order,
        with the format scales applied (``c`` fields in units, not hundredths). Text
        fields are arrays of ``str``; ``a`` fields are ``(n, 32)`` int arrays. FMT,
        FMTU, UNIT and MULT records are included like any other.
    """
    reader = _open_reader(path)
    if reader is None:
        return {}
    lists: dict[str, dict[str, list]] = {}
    try:
        while True:
            m = reader.recv_msg()
            if m is None:
                break
            name = m.get_type()
            cols = lists.get(name)
            if cols is None:
                cols = lists[name] = {label: [] for label in m.fmt.columns}
            for label, values in cols.items():
                v = getattr(m, label)
                values.append(list(v) if m.fmt.format[m.fmt.colhash[label]] == "a" else v)
    finally:
        _close_reader(reader)
    return {name: {k: np.asarray(v) for k, v in cols.items()} for name, cols in lists.items()}


def read_units(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """Unit of every field as pymavlink resolves it from FMTU, UNIT and MULT.

    Returns
    -------
    dict
        Message name -> label -> unit string (e.g. ``"rad/s"``, ``"us"``; ``""`` for none).
    """
    reader = _open_reader(path)
    if reader is None:
        return {}
    try:
        return {
            fmt.name: {label: fmt.get_unit(label) for label in fmt.columns}
            for fmt in reader.formats.values()
        }
    finally:
        _close_reader(reader)


def _close_reader(reader: Any) -> None:
    # Release the file and its memory map now rather than at garbage collection, so the
    # file can be deleted or rewritten straight after (and on every platform).
    try:
        reader.data_map.close()
    except Exception:
        pass
    try:
        reader.filehandle.close()
    except Exception:
        pass


def read_log_fast(
    path: str | os.PathLike, names: Iterable[str] | None = None
) -> dict[str, dict[str, np.ndarray]]:
    """Read numeric messages of a ``.bin`` log with numpy; same result as :func:`read_log`.

    Walks the record headers once, then decodes each message type in one go with a
    structured dtype (pymavlink decodes record by record, which is minutes for a long
    campaign's log). Text fields are decoded to ``str`` too; a record cut off at the end
    of the file is ignored, and so is anything after bytes that are not a record header.

    Parameters
    ----------
    names : iterable of str, optional
        Only these message types (FMT is always read).
    """
    data = np.fromfile(os.fspath(path), dtype=np.uint8)
    buf = data.tobytes()
    n = len(buf)
    want = set(names) if names is not None else None
    fmts: dict[int, tuple[str, int, str, list[str]]] = {128: ("FMT", 89, "BBnNZ", [])}
    offsets: dict[int, list[int]] = {}
    i = 0
    while i + 3 <= n:
        if buf[i] != 0xA3 or buf[i + 1] != 0x95:
            break  # not a record: stop, as the readers do at garbage
        mid = buf[i + 2]
        f = fmts.get(mid)
        if f is None:
            break
        length = f[1]
        if i + length > n:
            break  # truncated last record
        if mid == 128:
            typ, ln = buf[i + 3], buf[i + 4]
            name = buf[i + 5 : i + 9].rstrip(b"\0").decode("ascii", "replace")
            fmt = buf[i + 9 : i + 25].rstrip(b"\0").decode("ascii", "replace")
            labels = buf[i + 25 : i + 89].rstrip(b"\0").decode("ascii", "replace").split(",")
            fmts[typ] = (name, ln, fmt, labels)
        else:
            offsets.setdefault(mid, []).append(i)
        i += length
    out: dict[str, dict[str, np.ndarray]] = {}
    for mid, offs in offsets.items():
        name, length, fmt, labels = fmts[mid]
        if want is not None and name not in want:
            continue
        fields = [("_hdr", "V3")] + [
            (lb, _FORMATS[c][1]) for lb, c in zip(labels, fmt, strict=True)
        ]
        dt = np.dtype(fields)
        if dt.itemsize != length:
            continue  # a format this reader does not know the size of
        idx = np.asarray(offs)[:, None] + np.arange(length)[None, :]
        rec = data[idx].reshape(-1).view(dt)
        cols: dict[str, np.ndarray] = {}
        for lb, c in zip(labels, fmt, strict=True):
            col = rec[lb]
            kind = _FORMATS[c][3]
            scale = _FORMATS[c][2]
            if kind == "str":
                col = np.array([v.rstrip(b"\0").decode("ascii", "replace") for v in col])
            elif scale is not None:
                col = col.astype(float) / scale
            elif c == "M":
                col = col.astype(np.int64)
            cols[lb] = col
        out[name] = cols
    return out
