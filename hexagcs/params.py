"""Vehicle parameters: fetch, get, set with verification, ``.param`` files, upload.

The parameter protocol (PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET answered by
PARAM_VALUE) as MAVProxy and QGroundControl use it with ArduPilot, plus ArduPilot's
fast path: the whole table as one packed file, ``@PARAM/param.pck``, over MAVLink FTP
(one burst instead of a packet per parameter). A set is verified by the PARAM_VALUE
echo, which must carry the new value to float32 precision; it is sent again up to three
times, and a refusal is reported with the STATUSTEXT the vehicle sent about it. A set
whose echo does not come is read back (PARAM_REQUEST_READ) before it counts as
unanswered: on a lossy link the echo is lost as often as the set, and a value that reads
back as requested was applied. Only an echo that carries another value is a refusal. Integer
parameters travel as floats holding the integer (ArduPilot's "C cast" encoding) or, for an
autopilot whose profile says so (PX4), bytewise: the float's four bytes are the integer's
(:func:`decode_value`, :func:`encode_value`).
Files are read and written by :mod:`hexagcs.paramfile` (MAVProxy's format).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import struct
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from hexagcs import paramfile
from hexagcs.errors import FileFormatError, NoVehicleError, RefusedError
from hexagcs.link.connection import MavConnection
from hexagcs.link.ftp import FtpClient, FtpError
from hexagcs.link.mav import M, text_field
from hexagcs.link.telemetry import Telemetry

PCK_PATH = "@PARAM/param.pck"
PCK_MAGIC = 0x671B
PCK_MAGIC_DEFAULTS = 0x671C
# ArduPilot's AP_PARAM types in param.pck → MAV_PARAM_TYPE and struct format.
_PCK_TYPES = {
    1: (M.MAV_PARAM_TYPE_INT8, "<b"),
    2: (M.MAV_PARAM_TYPE_INT16, "<h"),
    3: (M.MAV_PARAM_TYPE_INT32, "<i"),
    4: (M.MAV_PARAM_TYPE_REAL32, "<f"),
}
SET_WINDOW = 8  # PARAM_SETs in flight at once during an upload
#: Integer MAV_PARAM_TYPEs → struct format of the integer in the float field's bytes.
_INT_FORMATS = {
    M.MAV_PARAM_TYPE_UINT8: "<B",
    M.MAV_PARAM_TYPE_INT8: "<b",
    M.MAV_PARAM_TYPE_UINT16: "<H",
    M.MAV_PARAM_TYPE_INT16: "<h",
    M.MAV_PARAM_TYPE_UINT32: "<I",
    M.MAV_PARAM_TYPE_INT32: "<i",
}
ENCODINGS = ("cast", "bytewise")
_FLOAT = struct.Struct("<f")
REASON_WAIT_S = 0.3


def decode_value(wire: bytes, ptype: int, encoding: str = "cast") -> float:
    """The value of a PARAM_VALUE whose float field had the four bytes ``wire``.

    With ``encoding`` "bytewise" an integer type's value is the integer in those bytes;
    otherwise the float itself.
    """
    raw = bytes(wire[:4]).ljust(4, b"\0")
    fmt = _INT_FORMATS.get(ptype)
    if encoding == "bytewise" and fmt is not None:
        return float(struct.unpack_from(fmt, raw)[0])
    return float(_FLOAT.unpack(raw)[0])


def encode_value(value: float, ptype: int, encoding: str = "cast") -> float:
    """The float to send in PARAM_SET's ``param_value`` for ``value``.

    Raises
    ------
    ValueError
        For a bytewise integer that is not a whole number in its type's range, or whose
        bytes read as a signalling NaN (a float cannot carry those unchanged).
    """
    fmt = _INT_FORMATS.get(ptype)
    if encoding != "bytewise" or fmt is None:
        return float(value)
    if value != int(value):
        raise ValueError(f"{value:g} is not a whole number")
    try:
        raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
    except struct.error:
        raise ValueError(f"{value:g} is out of the parameter type's range") from None
    carried = _FLOAT.unpack(raw)[0]
    if _FLOAT.pack(carried) != raw:
        raise ValueError(f"{value:g} cannot travel bytewise in a float (a signalling NaN)")
    return carried


def _wire_bytes(m: Any) -> bytes:
    """The four bytes of PARAM_VALUE's ``param_value`` as received: the payload starts
    with it, after a header of 10 bytes (MAVLink 2, which may have cut trailing zeros) or
    6 (MAVLink 1). Read from the frame, as a float that went through Python's double
    may not keep a NaN's bits."""
    buf = m.get_msgbuf() if hasattr(m, "get_msgbuf") else b""
    if len(buf) >= 6 and buf[0] in (0xFD, 0xFE):
        start = 10 if buf[0] == 0xFD else 6
        length = min(buf[1], 4)
        return bytes(buf[start : start + length]).ljust(4, b"\0")
    return _FLOAT.pack(float(m.param_value))


@dataclass(frozen=True)
class ParamInfo:
    """One parameter as the vehicle reported it."""

    name: str
    value: float
    type: int  # MAV_PARAM_TYPE
    index: int  # -1 when unknown
    #: The float field's four bytes as received (empty when not from a PARAM_VALUE).
    wire: bytes = b""

    @property
    def is_integer(self) -> bool:
        return self.type != M.MAV_PARAM_TYPE_REAL32 and self.type != M.MAV_PARAM_TYPE_REAL64


def same_value(a: float, b: float) -> bool:
    """True when ``a`` and ``b`` are the same parameter value as a float32 carries it.

    Relative 1e-6 (a float32 keeps 7 significant digits), so that a tiny derivative
    gain is compared as carefully as a large rate limit.
    """
    if a == b:
        return True
    if not (math.isfinite(a) and math.isfinite(b)):
        return False
    return abs(a - b) <= 1e-6 * max(abs(a), abs(b))


@dataclass(frozen=True)
class UploadEntry:
    """The outcome for one parameter of :meth:`Params.upload`."""

    name: str
    status: str  # "set", "unchanged", "refused" or "unanswered"
    old: float | None
    new: float
    reason: str = ""


@dataclass
class UploadReport:
    """Every parameter of an upload, in the order given."""

    entries: list[UploadEntry] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when every parameter was set or already had its value."""
        return all(e.status in ("set", "unchanged") for e in self.entries)

    def count(self, status: str) -> int:
        return sum(1 for e in self.entries if e.status == status)

    @property
    def refused(self) -> list[UploadEntry]:
        return [e for e in self.entries if e.status == "refused"]

    @property
    def unanswered(self) -> list[UploadEntry]:
        return [e for e in self.entries if e.status == "unanswered"]

    def summary(self) -> str:
        """One line: how many were set, unchanged and refused, and the first refusal's
        parameter and reason."""
        text = (
            f"{self.count('set')} set, {self.count('unchanged')} unchanged, "
            f"{self.count('refused')} refused"
        )
        if self.refused:
            text += f" ({self.refused[0].name}: {self.refused[0].reason})"
        return text

    def error(self, what: str) -> RefusedError | NoVehicleError | None:
        """The error an upload that is not :attr:`ok` amounts to, or None.

        A refusal by the vehicle if any parameter was refused (as ``set`` raises it),
        otherwise no answer; ``what`` starts the message.
        """
        bad = self.refused or self.unanswered
        if not bad:
            return None
        text = f"{what}: " + "; ".join(f"{e.name}: {e.reason}" for e in bad)
        return RefusedError(text) if self.refused else NoVehicleError(text)

    def as_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "set": self.count("set"),
            "unchanged": self.count("unchanged"),
            "refused": self.count("refused"),
            "unanswered": self.count("unanswered"),
            "params": [e.__dict__ for e in self.entries],
        }


def parse_pck(data: bytes) -> list[ParamInfo]:
    """Decode ArduPilot's packed parameter file.

    Raises
    ------
    FileFormatError
        For a bad magic number or a truncated entry.
    """
    if len(data) < 6:
        raise FileFormatError("param.pck: too short")
    magic, count, _total = struct.unpack_from("<HHH", data)
    if magic not in (PCK_MAGIC, PCK_MAGIC_DEFAULTS):
        raise FileFormatError(f"param.pck: bad magic 0x{magic:04x}")
    out: list[ParamInfo] = []
    pos = 6
    last = b""
    try:
        while len(out) < count and pos < len(data):
            tbyte = data[pos]
            if tbyte == 0:
                pos += 1  # padding so an entry does not straddle a transfer block
                continue
            ptype, flags = tbyte & 0x0F, tbyte >> 4
            lbyte = data[pos + 1]
            common, rest_len = lbyte & 0x0F, (lbyte >> 4) + 1
            pos += 2
            name = last[:common] + data[pos : pos + rest_len]
            pos += rest_len
            mav_type, fmt = _PCK_TYPES[ptype]
            (value,) = struct.unpack_from(fmt, data, pos)
            pos += struct.calcsize(fmt)
            if flags & 1:
                pos += struct.calcsize(fmt)  # default value follows; not needed here
            if pos > len(data):
                raise IndexError
            out.append(ParamInfo(name.decode("ascii"), float(value), mav_type, len(out)))
            last = name
    except (IndexError, KeyError, struct.error, UnicodeDecodeError):
        raise FileFormatError(f"param.pck: bad entry after {len(out)} parameters") from None
    if len(out) != count:
        raise FileFormatError(f"param.pck: {len(out)} of {count} parameters")
    return out


class Params:
    """Parameters of one vehicle (``vehicle.param``).

    Parameters
    ----------
    conn : MavConnection
        The link.
    telemetry : Telemetry
        Target ids and STATUSTEXTs (refusal reasons).
    ftp : FtpClient, optional
        For the ``@PARAM/param.pck`` fast path.
    """

    def __init__(self, conn: MavConnection, telemetry: Telemetry, ftp: FtpClient | None) -> None:
        self.conn = conn
        self.tm = telemetry
        self.ftp = ftp
        self.cache: dict[str, ParamInfo] = {}
        self.count: int | None = None  # parameters on the vehicle, once known
        self.complete = False  # the cache holds every parameter
        self._ftp_ok = ftp is not None
        #: How integers travel in the float field: "cast" or "bytewise" (see
        #: :meth:`set_encoding`).
        self.encoding = "cast"
        self._pending: dict[str, list[asyncio.Future]] = {}
        self._listing: dict[int, str] | None = None
        self._list_task: asyncio.Task | None = None  # the list fetch in flight
        self._listing_event: asyncio.Event | None = None
        self._sub = conn.subscribe(self._on_value, ("PARAM_VALUE",))

    def set_encoding(self, encoding: str, ftp: bool = True) -> None:
        """Read and write integers as the autopilot carries them (``encoding`` "cast" or
        "bytewise"); ``ftp`` False never asks for ``@PARAM/param.pck``. Parameters
        already cached are decoded again from the bytes received."""
        if encoding not in ENCODINGS:
            raise ValueError(f"unknown parameter encoding {encoding!r}")
        self.encoding = encoding
        self._ftp_ok = self._ftp_ok and ftp
        for name, p in list(self.cache.items()):
            if p.wire:
                value = decode_value(p.wire, p.type, encoding)
                self.cache[name] = ParamInfo(p.name, value, p.type, p.index, p.wire)

    # -- incoming --------------------------------------------------------------------

    def _on_value(self, m: Any) -> None:
        if m.get_srcSystem() != self.tm.target_system:
            return
        name = text_field(m.param_id)
        ptype = int(m.param_type)
        wire = _wire_bytes(m)
        value = decode_value(wire, ptype, self.encoding)
        info = ParamInfo(name, value, ptype, int(m.param_index), wire)
        self.cache[name] = info
        if m.param_count and m.param_count != 0xFFFF:
            self.count = int(m.param_count)
        if self._listing is not None and 0 <= info.index < 0xFFFF:
            self._listing[info.index] = name
            if self._listing_event is not None:
                self._listing_event.set()
        for fut in self._pending.pop(name, ()):
            if not fut.done():
                fut.set_result(info)

    def _expect(self, name: str) -> asyncio.Future:
        fut = asyncio.get_running_loop().create_future()
        self._pending.setdefault(name, []).append(fut)
        return fut

    def _drop(self, name: str, fut: asyncio.Future) -> None:
        futs = self._pending.get(name)
        if futs and fut in futs:
            futs.remove(fut)
            if not futs:
                del self._pending[name]

    # -- fetch -----------------------------------------------------------------------

    def values(self) -> dict[str, float]:
        """Name → value of every cached parameter."""
        return {n: p.value for n, p in self.cache.items()}

    async def fetch_all(self, timeout: float = 30.0, use_ftp: bool = True) -> dict[str, float]:
        """Every parameter of the vehicle, name → value (also kept in :attr:`cache`).

        Tries ``@PARAM/param.pck`` over FTP first when ``use_ftp``; falls back to
        PARAM_REQUEST_LIST, then asks for each missing index by PARAM_REQUEST_READ.

        Raises
        ------
        NoVehicleError
            When the list is still incomplete after ``timeout`` seconds.
        """
        if use_ftp and self._ftp_ok and self.ftp is not None:
            try:
                _, data = await self.ftp.read(PCK_PATH)
                params = parse_pck(data or b"")
            except (FtpError, NoVehicleError, FileFormatError):
                self._ftp_ok = False  # not served (or broken): use the classic protocol
            else:
                self.cache = {p.name: p for p in params}
                self.count = len(params)
                self.complete = True
                return self.values()
        # One list fetch at a time: reads that lost every try may ask for it together.
        if self._list_task is None or self._list_task.done():
            self._list_task = asyncio.ensure_future(self._fetch_list(timeout))
        await asyncio.shield(self._list_task)
        return self.values()

    async def _fetch_list(self, timeout: float) -> None:
        tm = self.tm
        self._listing = {}
        self._listing_event = asyncio.Event()
        end = time.monotonic() + timeout
        idle = 0.3
        try:
            self.conn.send(
                M.MAVLink_param_request_list_message(tm.target_system, tm.target_component)
            )
            last_list = time.monotonic()
            while True:
                n = self.count
                if n is not None and len(self._listing) >= n:
                    break
                left = end - time.monotonic()
                if left <= 0:
                    got = len(self._listing)
                    raise NoVehicleError(
                        f"parameter list incomplete after {timeout:g} s ({got} of {n or '?'})"
                    )
                self._listing_event.clear()
                try:
                    await asyncio.wait_for(self._listing_event.wait(), min(idle, left))
                    continue
                except TimeoutError:
                    pass
                if n is None:
                    if time.monotonic() - last_list > 1.0:
                        self.conn.send(
                            M.MAVLink_param_request_list_message(
                                tm.target_system, tm.target_component
                            )
                        )
                        last_list = time.monotonic()
                    continue
                # Quiet: the stream is over. Ask for what it lost, one index at a time.
                for i in [i for i in range(n) if i not in self._listing][:50]:
                    self.conn.send(
                        M.MAVLink_param_request_read_message(
                            tm.target_system, tm.target_component, b"", i
                        )
                    )
            names = set(self._listing.values())
            self.cache = {k: v for k, v in self.cache.items() if k in names}
            self.complete = True
        finally:
            self._listing = None
            self._listing_event = None

    async def get_info(self, name: str, timeout: float = 1.0, retries: int = 3) -> ParamInfo:
        """Read one parameter from the vehicle (PARAM_REQUEST_READ by name).

        A vehicle answers nothing for a name it does not have (as ArduPilot does), and
        nothing either when the link loses every try. An unanswered read fetches the whole
        list (:meth:`fetch_all`, which asks again for what the link loses) to tell the two
        apart, unless the list is known and lacks the name; a name the list has is read
        from the list fetched again.

        Raises
        ------
        RefusedError
            When the vehicle has no such parameter.
        NoVehicleError
            When neither the read nor the list gets through.
        """
        tm = self.tm
        for _ in range(retries):
            fut = self._expect(name)
            self.conn.send(
                M.MAVLink_param_request_read_message(
                    tm.target_system, tm.target_component, name.encode(), -1
                )
            )
            try:
                return await asyncio.wait_for(fut, timeout)
            except TimeoutError:
                self._drop(name, fut)
                if self.complete and name not in self.cache:
                    break
        if not self.complete or name in self.cache:
            # Unknown whether it exists, or known to exist with every read lost: the list
            # (asked again for what the link loses) tells, with the value as it is now.
            await self.fetch_all()
            if name in self.cache:
                return self.cache[name]
        raise RefusedError(f"{name}: no such parameter on the vehicle")

    async def get(self, name: str, timeout: float = 1.0, retries: int = 3) -> float:
        """Value of ``name`` read from the vehicle now."""
        return (await self.get_info(name, timeout, retries)).value

    # -- set -------------------------------------------------------------------------

    async def set(self, name: str, value: float, timeout: float = 1.0, retries: int = 3) -> float:
        """Set ``name`` and verify the echo; returns the value the vehicle confirmed.

        Each try sends PARAM_SET and waits ``timeout`` for the echo; without one it reads
        the value back, and a value that reads as requested was applied (the echo was
        lost). Before giving up it reads the value ``2 * retries`` more times. An echo
        of another value with no reason from the vehicle is checked the same way: it
        may be an answer to an earlier read that arrived in the echo's place.

        Raises
        ------
        RefusedError
            When the vehicle echoes another value (with its STATUSTEXT reason, if it
            sent one) or has no such parameter.
        NoVehicleError
            When no echo comes after every try and no read shows the new value.
        """
        value = float(value)
        if not math.isfinite(value):
            raise RefusedError(f"{name}: value must be finite")
        info = self.cache.get(name)
        if info is None:
            if self.complete:
                raise RefusedError(f"{name}: no such parameter on the vehicle")
            info = await self.get_info(name)
        try:
            carried = encode_value(value, info.type, self.encoding)
        except ValueError as exc:
            raise RefusedError(f"{name}: an integer parameter; {exc}") from None
        tm = self.tm
        seq = tm.text_seq
        last: ParamInfo | None = None
        read: ParamInfo | None = None
        for _ in range(retries):
            fut = self._expect(name)
            self.conn.send(
                M.MAVLink_param_set_message(
                    tm.target_system, tm.target_component, name.encode(), carried, info.type
                )
            )
            try:
                echo = await asyncio.wait_for(fut, timeout)
            except TimeoutError:
                self._drop(name, fut)
                read = await self._read_back(name, timeout) or read
                if read is not None and same_value(read.value, value):
                    return read.value
                continue
            if same_value(echo.value, value):
                return echo.value
            last = echo
            if self._reasons(name, seq):
                break  # refused, and told why: asking again would not change that
        if last is None:
            for _ in range(2 * retries):
                read = await self._read_back(name, timeout) or read
                if read is not None and same_value(read.value, value):
                    return read.value
            if read is not None and self._reasons(name, seq):
                last = read  # the refusal's echo was lost, not its reason
        elif not self._reasons(name, seq):
            # An echo of another value without a reason may be a late answer to an earlier
            # read, taken for the echo while the real one was lost: the vehicle's value
            # now decides, read until two reads agree.
            confirmed = await self._settled_value(name, value, timeout, 2 * retries)
            if confirmed is not None and same_value(confirmed.value, value):
                return confirmed.value
            if not self._reasons(name, seq):
                # Nothing the vehicle said refuses it: over a lossy link every set may
                # have been lost, and the other value was only ever what it had.
                now = confirmed or last
                raise self.conn.no_answer(
                    f"{name}: no answer to PARAM_SET after {retries} tries; it reads {now.value:g}"
                )
            last = confirmed or last
        if last is None:
            still = f"; it reads {read.value:g}" if read is not None else ""
            raise self.conn.no_answer(
                f"{name}: no answer to PARAM_SET after {retries} tries{still}"
            )
        reason = self._reasons(name, seq)
        if not reason:
            try:
                await tm.wait_for(lambda t: bool(self._reasons(name, seq)), REASON_WAIT_S)
            except TimeoutError:
                pass
            reason = self._reasons(name, seq)
        msg = f"{name}: refused, vehicle kept {last.value:g}"
        raise RefusedError(msg + (f" ({reason})" if reason else ""))

    async def _settled_value(
        self, name: str, value: float, timeout: float, tries: int
    ) -> ParamInfo | None:
        """Read ``name`` until it shows ``value`` or two reads agree on another one."""
        seen: ParamInfo | None = None
        for _ in range(tries):
            read = await self._read_back(name, timeout)
            if read is None:
                continue
            if same_value(read.value, value) or (
                seen is not None and same_value(seen.value, read.value)
            ):
                return read
            seen = read
        return seen

    async def _read_back(self, name: str, timeout: float) -> ParamInfo | None:
        """One PARAM_REQUEST_READ of ``name``: its PARAM_VALUE, or None without one."""
        try:
            return await self.get_info(name, timeout, retries=1)
        except RefusedError:
            return None

    def _reasons(self, name: str, seq: int) -> str:
        texts = [t.text for t in self.tm.texts_since(seq) if name in t.text]
        return "; ".join(dict.fromkeys(texts))

    async def upload(
        self,
        values: Mapping[str, float],
        progress: Callable[[UploadEntry], None] | None = None,
    ) -> UploadReport:
        """Set every parameter of ``values``: each is set, unchanged, refused or unanswered.

        Values the vehicle already has are not sent. Up to :data:`SET_WINDOW` sets are in
        flight at once. ``progress`` is called with each entry as it is decided.
        """
        if any(n not in self.cache for n in values) and not self.complete:
            await self.fetch_all()
        sem = asyncio.Semaphore(SET_WINDOW)

        async def one(name: str, new: float) -> UploadEntry:
            info = self.cache.get(name)
            if info is None:
                # Parameters may appear after the list was fetched (ArduPilot shows a
                # group's parameters once its enable parameter is set): ask for it.
                with contextlib.suppress(RefusedError, NoVehicleError):
                    info = await self.get_info(name)
            old = info.value if info is not None else None
            if info is None:
                entry = UploadEntry(name, "refused", None, new, "no such parameter on the vehicle")
            elif same_value(info.value, new):
                entry = UploadEntry(name, "unchanged", old, new)
            else:
                async with sem:
                    try:
                        await self.set(name, new)
                        entry = UploadEntry(name, "set", old, new)
                    except RefusedError as exc:
                        reason = str(exc).removeprefix(f"{name}: ")
                        entry = UploadEntry(name, "refused", old, new, reason)
                    except NoVehicleError as exc:
                        reason = str(exc).removeprefix(f"{name}: ")
                        entry = UploadEntry(name, "unanswered", old, new, reason)
            if progress is not None:
                progress(entry)
            return entry

        entries = await asyncio.gather(*(one(n, float(v)) for n, v in values.items()))
        return UploadReport(list(entries))

    # -- files -----------------------------------------------------------------------

    async def load(self, path: str | os.PathLike, **kw: Any) -> UploadReport:
        """Upload the parameters of a ``.param`` file (see :meth:`upload`).

        Hex values are accepted for the vehicle's integer parameters only.
        """
        return await self.upload(await self._read_file(path), **kw)

    async def _read_file(self, path: str | os.PathLike) -> dict[str, float]:
        if not self.complete:
            await self.fetch_all()
        integers = {n for n, p in self.cache.items() if p.is_integer}
        return paramfile.load(path, integer_names=integers)

    async def save(self, path: str | os.PathLike, comments: tuple[str, ...] = ()) -> int:
        """Fetch every parameter and write them to a ``.param`` file; returns the count."""
        values = await self.fetch_all()
        paramfile.save(path, values, comments)
        return len(values)

    async def diff(self, path: str | os.PathLike) -> list[paramfile.DiffEntry]:
        """Differences between a ``.param`` file (``a``) and the vehicle (``b``).

        Only names in the file are compared; a name the vehicle lacks has ``b`` None.
        """
        wanted = await self._read_file(path)
        current = {n: self.cache[n].value for n in wanted if n in self.cache}
        return [
            d
            for d in paramfile.diff(wanted, current, tol=0.0)
            if d.a is not None and (d.b is None or not same_value(d.a, d.b))
        ]

    def close(self) -> None:
        self._sub.cancel()
