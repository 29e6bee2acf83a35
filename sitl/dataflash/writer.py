"""The writer of one DataFlash log, record by record or in blocks from numpy columns."""

from __future__ import annotations

import io
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from sitl.dataflash.formats import (
    BUILTIN_IDS,
    FMT_ID,
    FMT_LENGTH,
    MAX_RECORD_LEN,
    MIN_META_TIME_US,
    MULTS,
    NAME_RE,
    TIME_FIELD,
    UNITS,
    Field,
    normalise_fields,
)
from sitl.dataflash.records import Message, column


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
        self._msgs: dict[str, Message] = {}
        self._by_id: dict[int, Message] = {}
        self._next_id = 1
        self.bytes_written = 0
        self.closed = False
        self._start_time = max(int(time_us), MIN_META_TIME_US)
        self._define_builtins()

    # -- definitions ---------------------------------------------------------------

    def _define_builtins(self) -> None:
        fmt = Message(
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
        t = TIME_FIELD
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
            self._register(Message(BUILTIN_IDS[name], name, fields))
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

    def _register(self, msg: Message) -> None:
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
        if not isinstance(name, str) or not NAME_RE.match(name):
            raise ValueError(f"bad message name {name!r} (1-4 letters, digits, underscore)")
        norm = normalise_fields(name, fields)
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
        msg = Message(self._allocate_id(), name, norm)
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

    def _msg(self, name: str) -> Message:
        try:
            return self._msgs[name]
        except KeyError:
            raise KeyError(f"message {name!r} is not defined") from None

    def _describe(self, msg: Message, time_us: int | None) -> None:
        """Buffer the FMT (and FMTU, given a time) of ``msg`` ahead of its first record."""
        fmt = self._msgs["FMT"]
        self._buf += fmt.pack((msg.id, msg.length, msg.name, msg.format, ",".join(msg.labels)))
        msg.described = True
        if time_us is not None:
            self._write_fmtu(msg, time_us)

    def _write_fmtu(self, msg: Message, time_us: int) -> None:
        fmtu = self._msgs["FMTU"]
        t = max(int(time_us), MIN_META_TIME_US)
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
            rec[f"f{i}"] = column(c, col, label, n)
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
