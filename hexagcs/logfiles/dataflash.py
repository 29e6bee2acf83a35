"""ArduPilot DataFlash (``.bin``) logs of any vehicle and version, read with numpy.

The log describes itself: each record is ``0xA3 0x95 <id>`` and the fields of message
``<id>``, packed little-endian; an FMT record (id 128, 89 bytes) gives a message's id,
length, name, format characters and column names before its first record; FMTU records
give each column's unit and multiplier ids, resolved through the UNIT and MULT records.
This reader trusts nothing else: no schema of any firmware is built in.

It walks the record boundaries once (a compiled loop over the bytes: a record's length
comes from its FMT, which may appear anywhere before it), then decodes only the message
types asked for, each in one go through a numpy structured dtype. Values are those of
pymavlink's ``DFReader``, bit for bit: the format characters ``c``/``C``/``e``/``E``
(hundredths) and ``L`` (1e-7) are divided out as DFReader does; MULT multipliers are not
applied to values (DFReader uses them only for unit labels) but are kept per column in
:attr:`hexagcs.logfiles.flightlog.Topic.scale`. Bytes that are not a record of a known
type are skipped and counted (as DFReader skips them), a record cut off at the end of the
file is dropped and noted.

Public API
----------
:func:`read` → :class:`DataFlashLog` (raw columns, formats, counts, parameters, modes,
provenance); :func:`load` → :class:`~hexagcs.logfiles.flightlog.FlightLog`;
:func:`read_messages` → ``{name: {column: array}}``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexagcs.logfiles.dataflash_meta import fill_metadata, record_times
from hexagcs.logfiles.flightlog import (
    FlightLog,
    LogError,
    ModeChange,
    Provenance,
    Topic,
    clock_trouble,
)
from sitl.fileio import atomic_write_bytes

HEAD = (0xA3, 0x95)
FMT_ID = 128
FMT_LENGTH = 89

#: DataFlash format character → (numpy dtype, DFReader's multiplier or None, kind).
FORMAT_CHARS: dict[str, tuple[str | tuple, float | None, str]] = {
    "a": (("<i2", (32,)), None, "array"),
    "b": ("<i1", None, "int"),
    "B": ("<u1", None, "int"),
    "g": ("<f2", None, "float"),
    "h": ("<i2", None, "int"),
    "H": ("<u2", None, "int"),
    "i": ("<i4", None, "int"),
    "I": ("<u4", None, "int"),
    "f": ("<f4", None, "float"),
    "n": ("S4", None, "str"),
    "N": ("S16", None, "str"),
    "Z": ("S64", None, "str"),
    "c": ("<i2", 0.01, "float"),
    "C": ("<u2", 0.01, "float"),
    "e": ("<i4", 0.01, "float"),
    "E": ("<u4", 0.01, "float"),
    "L": ("<i4", 1.0e-7, "float"),
    "d": ("<f8", None, "float"),
    # DFReader unpacks the flight-mode character as a signed byte
    "M": ("<i1", None, "int"),
    "q": ("<i8", None, "int"),
    "Q": ("<u8", None, "int"),
}

#: Messages read whatever is asked: parameters, modes, texts, version, arming, events.
ALWAYS = ("PARM", "MODE", "MSG", "VER", "ARM", "EV")


@dataclass(frozen=True)
class Format:
    """One message type as its FMT and FMTU records define it.

    Attributes
    ----------
    type_id, name, length, format, columns
        The FMT record: id, name, record length in bytes (header included), format
        characters, column names.
    units
        Column → unit label from UNIT (e.g. ``"deg/s"``; ``""`` when none).
    mults
        Column → multiplier from MULT (e.g. 1e-6 for TimeUS), None when not given.
    instance
        The column FMTU marks as instance (``#``), or None.
    """

    type_id: int
    name: str
    length: int
    format: str
    columns: tuple[str, ...]
    units: dict[str, str] = field(default_factory=dict)
    mults: dict[str, float | None] = field(default_factory=dict)
    instance: str | None = None

    def dtype(self) -> np.dtype:
        """The packed structured dtype of the record body (no header)."""
        fields = []
        for i, c in enumerate(self.format):
            name = self.columns[i] if i < len(self.columns) and self.columns[i] else f"_{i}"
            if name in (f[0] for f in fields):
                name = f"{name}_{i}"
            fields.append((name, FORMAT_CHARS[c][0]))
        return np.dtype(fields)

    def scale(self, column: str) -> float:
        """Factor turning the value DFReader gives into :attr:`units` (1 when already applied)."""
        i = self.columns.index(column)
        if FORMAT_CHARS[self.format[i]][1] is not None:
            return 1.0
        m = self.mults.get(column)
        return 1.0 if not m else float(m)

    def dfreader_unit(self, column: str) -> str:
        """The unit label DFReader shows (``"µs"``, ``"cm/s/s"``): for comparison."""
        prefixes = {0: "", 1: "", 1e-1: "d", 1e-2: "c", 1e-3: "m", 1e-6: "µ", 1e-9: "n"}
        unit = self.units.get(column, "")
        i = self.columns.index(column)
        mult = self.mults.get(column)
        if unit == "" or FORMAT_CHARS[self.format[i]][1] is not None or mult is None:
            return unit
        return prefixes[mult] + unit if mult in prefixes else f"{mult:.4g} {unit}"


def _headers(buf: np.ndarray) -> np.ndarray:
    """Offsets of every ``0xA3 0x95`` pair followed by a type byte (records and look-alikes)."""
    n = buf.size - 2  # a header needs its type byte too
    if n <= 0:
        return np.zeros(0, np.int64)
    # both header bytes in one compare: the file as 16-bit words, at even and odd offsets
    word = HEAD[0] | HEAD[1] << 8
    size = buf.size
    even = np.flatnonzero(buf[: size // 2 * 2].view("<u2") == word) * 2
    odd = np.flatnonzero(buf[1 : 1 + (size - 1) // 2 * 2].view("<u2") == word) * 2 + 1
    heads = np.concatenate([even, odd])
    heads.sort(kind="stable")
    return heads[heads < n]


def _fmt_lengths(buf: np.ndarray, heads: np.ndarray) -> dict[int, list[tuple[int, int]]]:
    """``{type id: [(offset of its FMT, length), ...]}`` from the FMT records among ``heads``.

    An FMT look-alike inside another record's payload is rejected when its name is not
    printable or its length disagrees with its own format characters.
    """
    fo = heads[(buf[heads + 2] == FMT_ID) & (heads + FMT_LENGTH <= buf.size)]
    out: dict[int, list[tuple[int, int]]] = {}
    if fo.size == 0:
        return out
    body = _bodies(buf, fo, 25)
    for off, row in zip(fo.tolist(), body.tolist(), strict=True):
        tid, length = row[0], row[1]
        name = bytes(row[2:6]).rstrip(b"\0")
        form = bytes(row[6:22]).rstrip(b"\0").decode("latin-1")
        if length < 3 or not name or not all(32 < c < 127 for c in name):
            continue
        if all(c in FORMAT_CHARS for c in form):
            size = sum(np.dtype(FORMAT_CHARS[c][0]).itemsize for c in form)
            if size + 3 != length:
                continue
        out.setdefault(tid, []).append((off, length))
    out.setdefault(FMT_ID, [(0, FMT_LENGTH)])
    return out


def _lengths_at(heads: np.ndarray, types: np.ndarray, defs: dict) -> np.ndarray:
    """The record length each header would have (-1 for a type no FMT defines)."""
    table = np.full(256, -1, np.int64)
    for tid, d in defs.items():
        table[tid] = d[0][1]
    lengths = table[types]
    for tid, d in defs.items():
        if len({ln for _, ln in d}) > 1:
            # redefined with another length: each record takes the definition before it
            sel = np.flatnonzero(types == tid)
            starts = np.array([o for o, _ in d])
            k = np.maximum(np.searchsorted(starts, heads[sel], side="right") - 1, 0)
            lengths[sel] = np.array([ln for _, ln in d])[k]
    return lengths


def record_offsets(buf: np.ndarray) -> tuple[np.ndarray, int, int, int]:
    """Start offsets of every record in ``buf`` (uint8), as DFReader's walk finds them.

    DFReader walks from byte 0: at a header of a known type it takes the record and jumps
    by its length, anywhere else it skips one byte. The same walk, vectorised: every
    header-like pair is a candidate, each candidate's successor is the first candidate at
    or after its end (a jump straight to the next record, or the resynchronisation after
    skipped bytes), and the records are the chain of successors from the first candidate.
    Look-alike headers inside payloads only break the trivial "next candidate" rule where
    they occur, so the chain is followed explicitly only there.

    Returns
    -------
    offsets, bad_bytes, bad_runs, truncated_bytes
        Record offsets; bytes skipped as not being a record of a known type, and in how
        many stretches; length of a last record cut off by the end of the file (0 if none).
    """
    n = buf.size
    heads = _headers(buf)
    types = buf[heads + 2]
    lengths = _lengths_at(heads, types, _fmt_lengths(buf, heads))
    known = lengths >= 3
    heads, lengths = heads[known], lengths[known]
    m = heads.size
    if m == 0:
        return heads, n, 1 if n else 0, 0
    ends = heads + lengths
    nxt = np.arange(1, m + 1)
    irregular = np.flatnonzero(ends[:-1] != heads[1:])
    nxt[irregular] = np.searchsorted(heads, ends[irregular], side="left")
    nxt[-1] = m
    on_path = np.zeros(m, bool)
    jumps = np.flatnonzero(nxt != np.arange(1, m + 1))
    cur, k = 0, 0
    while cur < m:
        k += int(np.searchsorted(jumps[k:], cur, side="left"))
        stop = int(jumps[k]) if k < jumps.size else m - 1
        on_path[cur : stop + 1] = True
        cur = int(nxt[stop]) if k < jumps.size else m
    offsets = heads[on_path]
    rec_ends = ends[on_path]
    truncated = 0
    if rec_ends[-1] > n:
        truncated = int(n - offsets[-1])
        offsets, rec_ends = offsets[:-1], rec_ends[:-1]
    covered = int((rec_ends - offsets).sum())
    gaps = np.count_nonzero(offsets[1:] != rec_ends[:-1]) if offsets.size else 0
    lead = bool(offsets.size and offsets[0] > 0)
    tail_end = int(rec_ends[-1]) if offsets.size else 0
    tail = n - tail_end - truncated
    bad = n - covered - truncated
    runs = int(gaps) + int(lead) + int(tail > 0)
    return offsets, int(bad), runs, truncated


def _spans(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Indices of the bytes of the records at ``starts`` with ``lengths``, in order."""
    lengths = np.asarray(lengths, dtype=np.int64)
    before = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    return np.repeat(np.asarray(starts, np.int64) - before, lengths) + np.arange(lengths.sum())


def _text(raw: bytes) -> str:
    """A text field as DFReader decodes it: UTF-8, else Latin-1, up to the first NUL."""
    try:
        s = raw.decode("utf-8")
    except UnicodeDecodeError:
        s = raw.decode("ISO-8859-1")
    return s.split("\0", 1)[0]


def _bodies(buf: np.ndarray, offsets: np.ndarray, length: int) -> np.ndarray:
    """The bodies (header stripped) of records at ``offsets``, as an (n, length-3) array."""
    if offsets.size == 0:
        return np.zeros((0, length - 3), np.uint8)
    # rows of a strided view: numpy copies each row whole, no index array per byte
    rows = np.lib.stride_tricks.sliding_window_view(buf, length - 3)
    return rows[offsets + 3]


def _columns(rec: np.ndarray, fmt: Format) -> dict[str, np.ndarray]:
    """DFReader's values of every named column of structured records ``rec``."""
    out: dict[str, np.ndarray] = {}
    names = rec.dtype.names
    for i, c in enumerate(fmt.format):
        if i >= len(fmt.columns) or not fmt.columns[i]:
            continue
        col = rec[names[i]]
        _, mult, kind = FORMAT_CHARS[c]
        if kind == "str":
            if fmt.name == "FILE" and c == "Z":
                # the raw bytes, as DFReader gives them (numpy dropped trailing NULs)
                out[fmt.columns[i]] = np.array(
                    [v.ljust(64, b"\0") for v in col.tolist()], dtype=object
                )
                continue
            # numpy's S dtype drops trailing NULs; DFReader's split at the first NUL is the same
            out[fmt.columns[i]] = np.array([_text(v) for v in col.tolist()], dtype=object)
        elif mult is not None:
            # DFReader divides by 1/mult ("more accurate than multiplying")
            out[fmt.columns[i]] = col.astype(np.float64) / (1 / mult)
        elif c == "g":
            out[fmt.columns[i]] = col.astype(np.float32)
        else:
            out[fmt.columns[i]] = np.ascontiguousarray(col).astype(col.dtype.newbyteorder("="))
    return out


@dataclass
class DataFlashLog:
    """A DataFlash log as :func:`read` found it.

    Attributes
    ----------
    path
        The file.
    size
        Its size in bytes.
    formats
        Message name → :class:`Format` (every type the log defines).
    counts
        Message name → number of records (every type, decoded or not).
    messages
        Message name → column → values (only the types decoded), DFReader's values.
    params, param_history
        Last value of every PARM name; the records of those stated more than once.
    modes, armed, airborne, provenance
        See :class:`~hexagcs.logfiles.flightlog.FlightLog`.
    texts
        ``(t, text)`` of every MSG record.
    bad_bytes, bad_runs, truncated_bytes
        Skipped bytes, in how many stretches, and a record cut off at the end.
    t_end
        Time of the last record (s since boot).
    """

    path: Path
    size: int
    formats: dict[str, Format]
    counts: dict[str, int]
    messages: dict[str, dict[str, np.ndarray]]
    params: dict[str, float] = field(default_factory=dict)
    param_history: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    modes: list[ModeChange] = field(default_factory=list)
    armed: list[tuple[float, float]] = field(default_factory=list)
    airborne: list[tuple[float, float]] = field(default_factory=list)
    texts: list[tuple[float, str]] = field(default_factory=list)
    provenance: Provenance = field(default_factory=lambda: Provenance("ArduPilot"))
    bad_bytes: int = 0
    bad_runs: int = 0
    truncated_bytes: int = 0
    t_start: float = 0.0
    t_end: float = 0.0
    skipped_formats: dict[str, str] = field(default_factory=dict)

    def topic(self, name: str) -> Topic:
        """Message ``name`` as a :class:`~hexagcs.logfiles.flightlog.Topic`."""
        if name not in self.messages:
            if name in self.skipped_formats:
                raise LogError(
                    f"{self.path.name}: {name} not readable ({self.skipped_formats[name]})"
                )
            raise LogError(f"{self.path.name}: no {name} records in the log")
        fmt = self.formats[name]
        cols = self.messages[name]
        return Topic(
            name=name, t=record_times(cols), fields=cols,
            units={c: fmt.units.get(c, "") for c in cols},
            scale={c: fmt.scale(c) for c in cols if c in fmt.columns},
            instance=fmt.instance,
        )  # fmt: skip

    def notes(self) -> list[str]:
        """What was skipped, one line each (empty for a clean log)."""
        out = []
        if self.bad_bytes:
            out.append(f"skipped {self.bad_bytes} bytes that were not records, in "
                       f"{self.bad_runs} stretch(es)")  # fmt: skip
        if self.truncated_bytes:
            out.append(f"the last record was cut off ({self.truncated_bytes} bytes)")
        for name, why in self.skipped_formats.items():
            out.append(f"{name}: {why}")
        for name, cols in self.messages.items():
            trouble = clock_trouble(record_times(cols)) if "TimeUS" in cols else None
            if trouble:
                out.append(f"{name}: {trouble[0]}: the log's clock is broken there; do not "
                           "model from these records (see hexagcs ident --window)")  # fmt: skip
        return out

    def flightlog(self) -> FlightLog:
        """The autopilot-independent :class:`~hexagcs.logfiles.flightlog.FlightLog`."""
        topics = {n: self.topic(n) for n in self.messages}
        return FlightLog(
            path=self.path, kind="dataflash", provenance=self.provenance, topics=topics,
            params=dict(self.params), param_history=dict(self.param_history),
            modes=list(self.modes), armed=list(self.armed), airborne=list(self.airborne),
            notes=self.notes(), t_end=self.t_end,
        )  # fmt: skip


def _read_bytes(path: Path) -> np.ndarray:
    try:
        return np.fromfile(os.fspath(path), dtype=np.uint8)
    except FileNotFoundError:
        raise LogError(f"no such file: {path}") from None
    except IsADirectoryError:
        raise LogError(f"{path}: a directory, not a log file") from None
    except OSError as exc:
        raise LogError(f"cannot read {path}: {exc.strerror or exc}") from None


def _formats(buf: np.ndarray, offsets: np.ndarray, types: np.ndarray) -> tuple[dict, dict]:
    """Every FMT record: ``{id: [(offset, Format), ...]}`` in log order, and the FMT format."""
    fmt_dtype = np.dtype([("Type", "u1"), ("Length", "u1"), ("Name", "S4"),
                          ("Format", "S16"), ("Columns", "S64")])  # fmt: skip
    fo = offsets[types == FMT_ID]
    rec = _bodies(buf, fo, FMT_LENGTH).view(fmt_dtype).reshape(-1)
    by_id: dict[int, list[tuple[int, Format]]] = {}
    for off, r in zip(fo.tolist(), rec.tolist(), strict=True):
        tid, length, name, form, cols = r
        name, form = _text(name), _text(form)
        columns = tuple(_text(cols).split(",")) if cols else ()
        if columns == ("",):
            columns = ()
        f = Format(int(tid), name, int(length), form, columns)
        by_id.setdefault(int(tid), []).append((off, f))
    return by_id


def _apply_units(formats: dict[int, Format], tables: dict[str, dict]) -> dict[int, Format]:
    """Attach FMTU's units, multipliers and instance columns to the formats."""
    units = {}
    mults = {}
    unit_cols = tables.get("UNIT")
    if unit_cols is not None:
        for uid, label in zip(unit_cols["Id"].tolist(), unit_cols["Label"].tolist(), strict=True):
            units[chr(uid % 256)] = label
    mult_cols = tables.get("MULT")
    if mult_cols is not None:
        for mid, m in zip(mult_cols["Id"].tolist(), mult_cols["Mult"].tolist(), strict=True):
            # logged as float cast to double: 7 significant digits, as DFReader rounds
            mults[chr(mid % 256)] = float(f"{m:.7g}")
    fmtu = tables.get("FMTU")
    if fmtu is None:
        return formats
    out = dict(formats)
    for tid, uids, mids in zip(fmtu["FmtType"].tolist(), fmtu["UnitIds"].tolist(),
                               fmtu["MultIds"].tolist(), strict=True):  # fmt: skip
        f = out.get(int(tid))
        if f is None:
            continue
        u = {c: units.get(uids[i], "") if i < len(uids) else "" for i, c in enumerate(f.columns)}
        m = {c: mults.get(mids[i]) if i < len(mids) else None for i, c in enumerate(f.columns)}
        inst = uids.find("#")
        instance = f.columns[inst] if 0 <= inst < len(f.columns) else None
        out[int(tid)] = Format(f.type_id, f.name, f.length, f.format, f.columns, u, m, instance)
    return out


def read(path: str | os.PathLike, types: Iterable[str] | None = None) -> DataFlashLog:
    """Read a DataFlash log.

    Parameters
    ----------
    path
        The ``.bin`` file.
    types
        Message names to decode (e.g. ``("RATE", "SIDD")``); None decodes every type.
        PARM, MODE, MSG, VER, ARM and EV (parameters, modes, provenance, armed and landed
        state) and the FMT/FMTU/UNIT/MULT tables are always read.

    Returns
    -------
    DataFlashLog

    Raises
    ------
    LogError
        When the file cannot be read or holds no DataFlash records.
    """
    path = Path(path)
    buf = _read_bytes(path)
    offsets, bad, runs, truncated = record_offsets(buf)
    types_of = buf[offsets + 2] if offsets.size else np.zeros(0, np.uint8)
    if not np.any(types_of == FMT_ID):
        raise LogError(f"{path}: not an ArduPilot DataFlash log (no FMT records)")
    by_id = _formats(buf, offsets, types_of)
    formats = {tid: fs[-1][1] for tid, fs in by_id.items()}
    counts_by_id = np.bincount(types_of, minlength=256)

    name_to_id = {f.name: tid for tid, f in formats.items()}
    tables: dict[str, dict] = {}
    for name in ("UNIT", "MULT", "FMTU"):
        tid = name_to_id.get(name)
        if tid is not None and counts_by_id[tid]:
            tables[name] = _decode_type(buf, offsets[types_of == tid], formats[tid], [])[0]
    formats = _apply_units(formats, {k: v for k, v in tables.items() if v is not None})

    wanted = set(name_to_id) if types is None else set(types) | set(ALWAYS)
    messages: dict[str, dict[str, np.ndarray]] = {}
    skipped: dict[str, str] = {}
    for name in sorted(wanted):
        tid = name_to_id.get(name)
        if tid is None or not counts_by_id[tid] or tid == FMT_ID:
            continue
        cols, why = _decode_type(buf, offsets[types_of == tid], formats[tid], by_id[tid])
        if cols is None:
            skipped[name] = why
        else:
            messages[name] = cols
    log = DataFlashLog(
        path=path, size=int(buf.size),
        formats={f.name: f for f in formats.values()},
        counts={formats[t].name: int(counts_by_id[t]) for t in formats if counts_by_id[t]},
        messages=messages, bad_bytes=bad, bad_runs=runs, truncated_bytes=truncated,
        skipped_formats=skipped,
    )  # fmt: skip
    log.t_start, log.t_end = _time_span(buf, offsets, types_of, formats)
    fill_metadata(log)
    return log


def _decode_type(buf, offs: np.ndarray, fmt: Format, history: list[tuple[int, Format]]):
    """Columns of one type; (None, why) when its format cannot be decoded."""
    bad_chars = sorted({c for c in fmt.format if c not in FORMAT_CHARS})
    if bad_chars:
        return None, f"unknown format character(s) {''.join(bad_chars)}"
    if len(history) > 1 and len({(f.length, f.format, f.columns) for _, f in history}) > 1:
        # redefined with another layout: keep the records of the last definition
        offs = offs[offs > history[-1][0]]
    dt = fmt.dtype()
    if dt.itemsize != fmt.length - 3:
        return None, f"FMT length {fmt.length} disagrees with format {fmt.format}"
    rec = _bodies(buf, offs, fmt.length).view(dt).reshape(-1)
    return _columns(rec, fmt), ""


def _time_span(buf, offsets, types_of, formats: dict[int, Format]) -> tuple[float, float]:
    """Time of the first and last records that carry a leading TimeUS (s)."""
    timed = np.array([tid in formats and formats[tid].format[:1] == "Q"
                      and formats[tid].columns[:1] == ("TimeUS",) for tid in range(256)])  # fmt: skip
    idx = np.flatnonzero(timed[types_of])
    if idx.size == 0:
        return 0.0, 0.0
    ends = []
    for i in (idx[:50], idx[-50:]):
        raw = _bodies(buf, offsets[i], 11).copy().view("<u8").reshape(-1)
        ends.append(raw)
    return float(ends[0].min()) * 1e-6, float(ends[1].max()) * 1e-6


def load(path: str | os.PathLike, types: Iterable[str] | None = None) -> FlightLog:
    """Read a DataFlash log into a :class:`~hexagcs.logfiles.flightlog.FlightLog`."""
    return read(path, types).flightlog()


def read_messages(
    path: str | os.PathLike, names: Iterable[str] | None = None
) -> dict[str, dict[str, np.ndarray]]:
    """``{message: {column: values}}`` of the types ``names`` (all when None), DFReader's values."""
    log = read(path, names)
    want = None if names is None else set(names)
    return {k: v for k, v in log.messages.items() if want is None or k in want}


#: Records in a row that must follow each other exactly where a stretch fetched from the
#: middle of a log is taken to begin: the bytes before are the tail of a cut record, in
#: which a look-alike header may sit.
CHAINED = 3


def whole_records_end(head: bytes) -> int:
    """Where the last whole record of the start of a log ``head`` ends (0 when none)."""
    buf = np.frombuffer(head, np.uint8)
    offsets, _, _, _ = record_offsets(buf)
    if offsets.size == 0:
        return 0
    lengths = _lengths_at(offsets, buf[offsets + 2], _fmt_lengths(buf, offsets))
    return int(offsets[-1] + lengths[-1])


def stitch(head: bytes, stretch: bytes) -> tuple[bytes, float, float]:
    """A valid log of the whole records of ``head`` (the start of a log, with its FMT
    records) followed by those of ``stretch`` (bytes from later in the same log, cut
    anywhere), and the times (s) of the first and last timed records kept of ``stretch``
    (inf and -inf when none). Records of different types are not strictly in time
    order: a record of a little after the first time may have been in the part cut off.

    The stretch's records are taken from the first of :data:`CHAINED` records in a row
    that each begin where the one before ends, as the walk of :func:`record_offsets`
    finds them with the head's formats; FMT records inside the stretch count too. A
    record cut off at the stretch's end is dropped.
    """
    head = head[: whole_records_end(head)]
    buf = np.frombuffer(head + stretch, np.uint8)
    offsets, _, _, _ = record_offsets(buf)
    lengths = _lengths_at(offsets, buf[offsets + 2], _fmt_lengths(buf, offsets))
    ends = offsets + lengths
    joined = offsets >= len(head)
    start = offsets.size
    for i in np.flatnonzero(joined).tolist():
        if i + CHAINED > offsets.size:
            break
        if np.all(ends[i : i + CHAINED - 1] == offsets[i + 1 : i + CHAINED]):
            start = i
            break
    keep = np.concatenate([np.flatnonzero(~joined), np.arange(start, offsets.size)])
    out = buf[_spans(offsets[keep], lengths[keep])].tobytes()
    by_id = {tid: fs[-1][1] for tid, fs in _formats(buf, offsets, buf[offsets + 2]).items()}
    tail = offsets[start:]
    tail = tail[_timed_types(by_id)[buf[tail + 2]]]
    if tail.size == 0:
        return out, np.inf, -np.inf
    times = _bodies(buf, tail[[0, -1]], 11).copy().view("<u8").reshape(-1) * 1e-6
    return out, float(times[0]), float(times[1])


def format_names(data: bytes) -> set[str]:
    """Names of the messages the FMT records in ``data`` (a log's bytes) define."""
    buf = np.frombuffer(data, np.uint8)
    offsets, _, _, _ = record_offsets(buf)
    fmts = _formats(buf, offsets, buf[offsets + 2])
    return {f.name for fs in fmts.values() for _, f in fs}


def header_counts(data: bytes) -> np.ndarray:
    """How often each type id (0…255) follows a record header (``0xA3 0x95``) in
    ``data``, bytes cut anywhere from a log: its records, and a look-alike now and then."""
    buf = np.frombuffer(data, np.uint8)
    heads = _headers(buf)
    return np.bincount(buf[heads + 2], minlength=256)


def defined_types(data: bytes) -> set[int]:
    """Type ids that the FMT records found in ``data`` define (FMT's own included)."""
    buf = np.frombuffer(data, np.uint8)
    return set(_fmt_lengths(buf, _headers(buf)))


def unknown_types(data: bytes) -> dict[int, int]:
    """Type ids of records in ``data`` (a log's start, or its head joined to a stretch)
    that no FMT record in it defines, and how often one was found: a header right where
    a record of a known type ends and no known record begins. (A look-alike header
    inside a payload does not sit there.)"""
    buf = np.frombuffer(data, np.uint8)
    offsets, _, _, _ = record_offsets(buf)
    if offsets.size < 2:
        return {}
    lengths = _lengths_at(offsets, buf[offsets + 2], _fmt_lengths(buf, offsets))
    ends = offsets[:-1] + lengths[:-1]
    gaps = ends[(ends != offsets[1:]) & (ends + 2 < buf.size)]
    real = (buf[gaps] == HEAD[0]) & (buf[gaps + 1] == HEAD[1])
    ids, counts = np.unique(buf[gaps[real] + 2], return_counts=True)
    return dict(zip(ids.tolist(), counts.tolist(), strict=True))


def format_records(data: bytes) -> dict[int, bytes]:
    """Type id → the bytes of the last FMT record in ``data`` (cut anywhere) that defines
    it: records that join the FMT records of a log's head."""
    buf = np.frombuffer(data, np.uint8)
    found = _fmt_lengths(buf, _headers(buf))
    return {
        tid: bytes(data[d[-1][0] : d[-1][0] + FMT_LENGTH])
        for tid, d in found.items()
        if tid != FMT_ID
    }


def _timed_types(by_id: dict[int, Format]) -> np.ndarray:
    """Type id → whether its records start with a TimeUS (µs, ``Q``)."""
    return np.array([tid in by_id and by_id[tid].columns[:1] == ("TimeUS",)
                     and by_id[tid].format[:1] == "Q" for tid in range(256)])  # fmt: skip


#: Records a cut log always keeps: its self-description, parameters, modes, texts, arming.
HEADER_TYPES = ("FMT", "FMTU", "UNIT", "MULT", "PARM", "MODE", "MSG", "VER", "ARM", "EV")


def cut(
    src: str | os.PathLike,
    dst: str | os.PathLike,
    types: Iterable[str] | None = None,
    t0: float | None = None,
    t1: float | None = None,
) -> int:
    """Write a smaller copy of a log, cut at record boundaries; returns its size in bytes.

    Keeps every record of :data:`HEADER_TYPES` and, of the other types (all, or only
    ``types``), the records with TimeUS in ``[t0, t1]`` seconds (records without TimeUS
    are kept). The result is a valid DataFlash log that DFReader reads.
    """
    buf = _read_bytes(Path(src))
    offsets, _, _, _ = record_offsets(buf)
    log = read(src, types=())
    by_id = {f.type_id: f for f in log.formats.values()}
    ids = buf[offsets + 2]
    keep_always = np.isin(ids, [log.formats[n].type_id for n in HEADER_TYPES if n in log.formats])
    wanted = np.ones(256, bool) if types is None else np.zeros(256, bool)
    if types is not None:
        for n in types:
            if n in log.formats:
                wanted[log.formats[n].type_id] = True
    keep = wanted[ids]
    timed = _timed_types(by_id)
    t = np.full(offsets.size, np.nan)
    sel = np.flatnonzero(timed[ids])
    t[sel] = _bodies(buf, offsets[sel], 11).copy().view("<u8").reshape(-1) * 1e-6
    in_span = np.ones(offsets.size, bool)
    if t0 is not None:
        in_span &= ~(t < t0)
    if t1 is not None:
        in_span &= ~(t > t1)
    keep = keep_always | (keep & in_span)
    lengths = np.array([by_id[i].length if i in by_id else 0 for i in range(256)])[ids]
    chosen = offsets[keep]
    out = buf[_spans(chosen, lengths[keep])].tobytes()
    atomic_write_bytes(Path(dst), out)
    return len(out)
