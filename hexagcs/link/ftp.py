"""MAVLink FTP client (FILE_TRANSFER_PROTOCOL): list, open, read and burst-read files.

Requests carry a 12-byte header (sequence, session, opcode, size, request opcode, burst
complete, padding, offset) and up to 239 data bytes. Control requests (open, list,
terminate, CRC) wait for the reply whose sequence number follows theirs, with retries.
A download runs two sessions on the same file: one streams burst reads from the highest
offset received, the other fills gaps with single reads, driven by
:class:`~hexagcs.link.transfer.Transfer`; a vehicle that keeps one session at a time
(ArduPilot) gets both on that one. Replies are read straight from the raw payload
(pymavlink would build a list of 251 integers for each).
"""

from __future__ import annotations

import asyncio
import struct
import time
from typing import NamedTuple

from hexagcs.errors import FileFormatError, NoVehicleError
from hexagcs.link.connection import MavConnection
from hexagcs.link.mav import M
from hexagcs.link.ranges import RangeSet
from hexagcs.link.telemetry import Telemetry
from hexagcs.link.transfer import MemorySink, ProgressCallback, Sink, Transfer

OP_TERMINATE = 1
OP_RESET = 2
OP_LIST = 3
OP_OPEN_RO = 4
OP_READ = 5
OP_CRC32 = 14
OP_BURST = 15
OP_ACK = 128
OP_NAK = 129

ERRORS = {
    0: "none",
    1: "failed",
    2: "failed (errno)",
    3: "invalid data size",
    4: "invalid session",
    5: "no sessions available",
    6: "end of file",
    7: "unknown command",
    8: "file exists",
    9: "file protected",
    10: "file not found",
}
ERR_FAIL = 1
ERR_EOF = 6
ERR_NOT_FOUND = 10

HDR = struct.Struct("<HBBBBBBI")
MAX_DATA = 239
MSG_ID = M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL


class FtpError(Exception):
    """The vehicle answered an FTP request with a NAK."""

    def __init__(self, opcode: int, code: int) -> None:
        self.code = code
        super().__init__(f"FTP opcode {opcode}: {ERRORS.get(code, f'error {code}')}")


class Reply(NamedTuple):
    seq: int
    session: int
    opcode: int
    req_opcode: int
    burst_complete: int
    offset: int
    data: bytes


class DirEntry(NamedTuple):
    """One entry of a directory listing."""

    kind: str  # "F" file, "D" directory, "S" skip
    name: str
    size: int


BURST_PACKETS = 128  # packets the vehicle sends for one burst request (ArduPilot, hexa-sitl)
#: The next burst is asked for once the current one has come this far, so that the
#: vehicle finds it queued and the stream has no round-trip pause between bursts.
BURST_AHEAD = 32


class _FtpDriver:
    """Burst reads alternating on two sessions, gap reads on a third.

    The vehicle queues a burst request behind the one it is sending unless it is for
    the same session; alternating two sessions keeps one burst always waiting.
    """

    max_gaps = 64  # single reads, answered at once: no queue on the vehicle to overflow
    gap_size = MAX_DATA

    def __init__(self, client: FtpClient, streams: tuple[int, int], fill: int, size: int):
        self.client = client
        self.streams = streams
        self.fill_session = fill
        self.size = size
        self._turn = 0
        self.latest_session = -1
        self.latest_start = 0

    def stream_from(self, offset: int) -> None:
        session = self.streams[self._turn]
        self._turn ^= 1
        self.latest_session, self.latest_start = session, offset
        self.client._send(OP_BURST, session, offset, size=MAX_DATA)

    def request_range(self, start: int, end: int) -> None:
        self.client._send(OP_READ, self.fill_session, start, size=end - start)

    def on_burst_packet(self, xfer: Transfer, r: Reply) -> None:
        if r.session != self.latest_session:
            return  # an older burst, already followed by the latest
        if r.burst_complete or len(r.data) < MAX_DATA:
            xfer.restart_stream()  # nothing queued behind it: ask from the top
        elif self.streams[0] == self.streams[1]:
            return  # one session: a new burst request would cut this one short
        elif r.offset >= self.latest_start + BURST_AHEAD * MAX_DATA:
            nxt = self.latest_start + BURST_PACKETS * MAX_DATA
            if nxt < self.size:
                self.stream_from(nxt)


class FtpClient:
    """MAVLink FTP to the vehicle's autopilot component.

    Parameters
    ----------
    conn : MavConnection
        The link.
    telemetry : Telemetry
        Gives the target system and component.
    """

    def __init__(self, conn: MavConnection, telemetry: Telemetry) -> None:
        self.conn = conn
        self.tm = telemetry
        self._seq = 0
        self._waiters: dict[int, asyncio.Future] = {}
        self._transfers: dict[int, tuple[Transfer, _FtpDriver]] = {}  # by session
        self._lock = asyncio.Lock()
        self._next_session = 0
        self.rtt: float | None = None
        self.last_requests = (
            0  # stream and gap requests of the last read  # seconds, smoothed over control requests
        )
        conn.set_raw_handler(MSG_ID, self._raw)

    # -- wire ------------------------------------------------------------------------

    def _send(
        self, opcode: int, session: int, offset: int = 0, data: bytes = b"", size=None
    ) -> int:
        self._seq = (self._seq + 1) & 0xFFFF
        hdr = HDR.pack(
            self._seq, session, opcode, len(data) if size is None else size, 0, 0, 0, offset
        )
        payload = (hdr + data).ljust(251, b"\0")
        self.conn.send(
            M.MAVLink_file_transfer_protocol_message(
                0, self.tm.target_system, self.tm.target_component, payload
            )
        )
        return self._seq

    def _raw(self, sysid: int, compid: int, payload: bytes) -> None:
        if payload[1] != self.conn.mav.srcSystem or payload[2] not in (
            0,
            self.conn.mav.srcComponent,
        ):
            return  # for another ground station
        seq, session, opcode, size, req_op, burst_complete, _, offset = HDR.unpack_from(payload, 3)
        data = payload[3 + HDR.size : 3 + HDR.size + min(size, MAX_DATA)]
        reply = Reply(seq, session, opcode, req_op, burst_complete, offset, data)
        if req_op in (OP_BURST, OP_READ) and session in self._transfers:
            self._transfer_reply(reply)
            return
        fut = self._waiters.pop((seq - 1) & 0xFFFF, None)
        if fut is not None and not fut.done():
            fut.set_result(reply)

    def _transfer_reply(self, r: Reply) -> None:
        xfer, driver = self._transfers[r.session]
        if r.opcode == OP_ACK:
            xfer.feed(r.offset, r.data)
            if r.req_opcode == OP_BURST:
                driver.on_burst_packet(xfer, r)
        elif r.opcode == OP_NAK:
            code = r.data[0] if r.data else ERR_FAIL
            if code == ERR_EOF:
                if r.req_opcode == OP_BURST and xfer.hwm < xfer.size:
                    xfer.file_ends_at(xfer.hwm)
            else:
                xfer.fail(FileFormatError(f"FTP read failed: {ERRORS.get(code, code)}"))

    async def _call(
        self,
        opcode: int,
        session: int = 0,
        offset: int = 0,
        data: bytes = b"",
        timeout: float | None = None,
        retries: int = 6,
    ) -> Reply:
        """Send a control request and return its ACK.

        Raises
        ------
        FtpError
            On a NAK.
        NoVehicleError
            When no reply comes after every try.
        """
        loop = asyncio.get_running_loop()
        if timeout is None:
            # A few round trips once one has been measured: a lost reply on a fast link
            # should not cost half a second.
            timeout = 0.5 if self.rtt is None else min(max(4 * self.rtt + 0.05, 0.1), 1.0)
        for attempt in range(retries):
            if attempt:
                # Each retry waits twice as long (up to 2 s): a vehicle starved of CPU for a
                # moment answers late rather than never, and six tries of 0.1 s measured
                # on a quick link gave it 0.6 s in all.
                timeout = min(2.0 * timeout, max(timeout, 2.0))
            seq = self._send(opcode, session, offset, data)
            fut = loop.create_future()
            self._waiters[seq] = fut
            sent = time.monotonic()
            try:
                reply = await asyncio.wait_for(fut, timeout)
            except TimeoutError:
                continue
            finally:
                self._waiters.pop(seq, None)
            rtt = time.monotonic() - sent
            self.rtt = rtt if self.rtt is None else 0.8 * self.rtt + 0.2 * rtt
            if reply.opcode == OP_NAK:
                raise FtpError(opcode, reply.data[0] if reply.data else ERR_FAIL)
            return reply
        raise self.conn.no_answer(f"no answer to FTP opcode {opcode} after {retries} tries")

    # -- operations ------------------------------------------------------------------

    async def list_dir(self, path: str) -> list[DirEntry]:
        """Entries of directory ``path``.

        Raises
        ------
        FtpError
            When the directory does not exist.
        """
        out: list[DirEntry] = []
        while True:
            try:
                r = await self._call(OP_LIST, 0, len(out), path.encode() + b"\0")
            except FtpError as exc:
                if exc.code == ERR_EOF:
                    return out
                raise
            entries = [e for e in r.data.split(b"\0") if e]
            if not entries:
                return out
            for e in entries:
                kind, rest = chr(e[0]), e[1:].decode("utf-8", "replace")
                name, _, size = rest.partition("\t")
                out.append(DirEntry(kind, name, int(size) if size.isdigit() else 0))

    async def open_ro(self, path: str) -> tuple[int, int]:
        """Open ``path`` for reading; returns ``(session, size)``."""
        for _ in range(8):
            session = self._next_session
            self._next_session = (self._next_session + 1) % 8
            try:
                r = await self._call(OP_OPEN_RO, session, 0, path.encode() + b"\0")
            except FtpError as exc:
                if exc.code == ERR_FAIL:
                    # That session number is still open (e.g. our earlier open's ACK was
                    # lost): close it and take another.
                    await self.terminate(session)
                    continue
                raise
            size = struct.unpack_from("<I", r.data.ljust(4, b"\0"))[0]
            return r.session, size
        raise FileFormatError(f"FTP: cannot open {path}: no free session")

    async def terminate(self, session: int) -> None:
        """Close a session (errors ignored: it may be closed already)."""
        try:
            await self._call(OP_TERMINATE, session, timeout=0.3, retries=2)
        except (FtpError, NoVehicleError):
            pass

    async def read(
        self,
        path: str,
        sink: Sink | None = None,
        received: RangeSet | None = None,
        progress: ProgressCallback | None = None,
        expected_size: int | None = None,
    ) -> tuple[int, bytes | None]:
        """Download ``path``; returns ``(size, data)`` (``data`` None with a ``sink``).

        Parameters
        ----------
        sink : Sink, optional
            Where chunks are written; in memory when omitted.
        received : RangeSet, optional
            Ranges the sink holds already (resume).
        progress : callable, optional
            Called with :class:`~hexagcs.link.transfer.Progress`.
        expected_size : int, optional
            Fail when the file does not have this size.

        Raises
        ------
        FtpError
            When the vehicle refuses (e.g. no such file).
        """
        async with self._lock:
            sessions: list[int] = []
            try:
                first, size = await self.open_ro(path)
                sessions.append(first)
                if expected_size is not None and size != expected_size:
                    raise FileFormatError(
                        f"{path}: {size} bytes over FTP, {expected_size} expected"
                    )
                try:
                    for _ in range(2):
                        sessions.append((await self.open_ro(path))[0])
                except (FtpError, FileFormatError):
                    # One session at a time (ArduPilot): bursts and gap reads share it.
                    del sessions[1:]
                    self._next_session = first
                streams = (sessions[0], sessions[1 % len(sessions)])
                mem = None
                if sink is None:
                    mem = MemorySink(size)
                    sink = mem
                xfer = Transfer(
                    size,
                    sink,
                    received,
                    progress,
                    gap_timeout=0.05,
                    # One session: a burst restarted while the last still runs doubles it.
                    idle_timeout=0.03 if len(sessions) > 1 else 0.5,
                    exact_size=expected_size is not None,
                )
                driver = _FtpDriver(self, streams, sessions[-1], size)
                for s in sessions:
                    self._transfers[s] = (xfer, driver)
                await xfer.run(driver)
                self.last_requests = xfer.requests
                size = xfer.size
            finally:
                for s in sessions:
                    self._transfers.pop(s, None)
                    await self.terminate(s)
        return size, (bytes(mem.data[:size]) if mem is not None else None)

    def close(self) -> None:
        self.conn.set_raw_handler(MSG_ID, None)
