"""Onboard logs: list, download (resumable, gap-filling, fast), erase.

The log protocol: LOG_REQUEST_LIST → one LOG_ENTRY per log; LOG_REQUEST_DATA(id, ofs,
count) → LOG_DATA chunks of 90 bytes; LOG_ERASE; LOG_REQUEST_END. A download asks for
the whole log once and lets the vehicle stream it; a chunk arriving beyond the highest
one received shows a gap, asked for at once with a LOG_REQUEST_DATA of just that range
(:class:`~hexagcs.link.transfer.Transfer`). LOG_DATA frames are read straight from the
datagram with :mod:`struct` after a CRC check, not decoded by pymavlink, which would
cap the rate far below what the link carries.

When the vehicle serves its logs over MAVLink FTP (ArduPilot and hexa-sitl do, under
``/APM/LOGS``; PX4 under ``/log/<date>/<time>.ulg``) the download uses burst reads
instead, 239 bytes a packet; the log protocol stays the fallback (``method="log"``
forces it).

:meth:`Logs.fetch_range` fetches only a byte range of a log, over the log protocol
(LOG_REQUEST_DATA of that range, gaps asked for again as in a download): the step test
of the terminal UI's tuning screen reads a stretch of a log that way.

A download writes ``NAME.part`` and a sidecar ``NAME.part.json`` listing the byte
ranges received; an interrupted download resumes from them, and the finished file is
size-checked, synced and renamed into place atomically.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import struct
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from hexagcs import jsontext
from hexagcs.errors import FileFormatError, NoVehicleError, RefusedError, UsageError
from hexagcs.link.connection import MavConnection
from hexagcs.link.ftp import FtpClient, FtpError
from hexagcs.link.mav import UINT32_MAX, M
from hexagcs.link.ranges import RangeSet
from hexagcs.link.telemetry import Telemetry
from hexagcs.link.transfer import ProgressCallback, Transfer
from sitl.fileio import atomic_write_text

CHUNK = 90
LOG_DATA_ID = M.MAVLINK_MSG_ID_LOG_DATA
_LOG_DATA = struct.Struct("<IHB")  # ofs, id, count; then data[90]
FTP_LOG_DIRS = ("/APM/LOGS", "logs")
PX4_LOG_DIR = "/log"
SIDECAR_EVERY_S = 0.5
METHODS = ("auto", "ftp", "log")


@dataclass(frozen=True)
class LogEntry:
    """One onboard log as LOG_ENTRY describes it."""

    id: int
    size: int
    time_utc: int  # seconds since the Unix epoch (0 if the vehicle does not know)
    num_logs: int
    last_log_num: int


@dataclass(frozen=True)
class DownloadResult:
    """What :meth:`Logs.download` did."""

    log_id: int
    path: str
    size: int
    seconds: float
    method: str  # "ftp" or "log"
    resumed: int  # bytes that were already in the .part file
    requests: int  # stream and gap requests sent

    @property
    def rate(self) -> float:
        """Bytes per second of this session (resumed bytes not counted)."""
        return (self.size - self.resumed) / self.seconds if self.seconds > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["bytes_per_s"] = round(self.rate, 1)
        return d


class PartFile:
    """A download in progress: ``PATH.part`` plus the sidecar of received ranges.

    Parameters
    ----------
    path : Path
        The final file.
    identity : dict
        What identifies the remote file (log id, size, time); a part whose sidecar
        says otherwise is discarded.
    resume : bool
        Reuse a matching part file.
    """

    def __init__(self, path: Path, identity: dict[str, Any], resume: bool = True) -> None:
        self.path = path
        self.part = path.with_name(path.name + ".part")
        self.sidecar = path.with_name(path.name + ".part.json")
        self.identity = identity
        self.received = RangeSet()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            if resume and self._load():
                self.fd = os.open(self.part, os.O_RDWR)
            else:
                self.fd = os.open(self.part, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as exc:
            raise FileFormatError(f"{self.part}: cannot write: {exc.strerror or exc}") from exc
        self.resumed = self.received.total
        self._saved = time.monotonic()

    def _load(self) -> bool:
        try:
            meta = json.loads(self.sidecar.read_text())
            if meta.get("identity") != self.identity or not self.part.exists():
                return False
            ranges = RangeSet((int(s), int(e)) for s, e in meta["ranges"])
        except (OSError, ValueError, KeyError, TypeError):
            return False
        # Only what the part file really holds counts (it may have been cut short).
        length = self.part.stat().st_size
        for s, e in ranges:
            if s < length:
                self.received.add(s, min(e, length))
        return True

    def write_at(self, offset: int, data: bytes) -> None:
        os.pwrite(self.fd, data, offset)
        now = time.monotonic()
        if now - self._saved > SIDECAR_EVERY_S:
            self.save_sidecar()

    def save_sidecar(self) -> None:
        """Record the ranges received so far (after the data they describe)."""
        self._saved = time.monotonic()
        meta = {"identity": self.identity, "ranges": self.received.as_list()}
        try:
            atomic_write_text(self.sidecar, jsontext.dumps(meta) + "\n")
        except OSError:
            pass  # resuming is a convenience; the download itself goes on

    def finish(self, size: int) -> None:
        """Truncate to ``size``, sync, rename into place, remove the sidecar."""
        try:
            os.ftruncate(self.fd, size)
            os.fsync(self.fd)
            os.close(self.fd)
            self.fd = -1
            if os.path.getsize(self.part) != size:
                raise FileFormatError(f"{self.part}: size check failed")
            os.replace(self.part, self.path)
            with contextlib.suppress(OSError):
                self.sidecar.unlink()
            dfd = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
        except OSError as exc:
            raise FileFormatError(f"{self.path}: cannot finish: {exc.strerror or exc}") from exc

    def abort(self) -> None:
        """Keep the part and its sidecar for a later resume."""
        if self.fd >= 0:
            self.save_sidecar()
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = -1


class _LogDataDriver:
    """LOG_REQUEST_DATA for the stream (to the end) and for gaps."""

    max_gaps = 48  # the vehicle keeps a limited queue of ranges (64 in hexa-sitl)
    gap_size = 8 * CHUNK

    def __init__(self, logs: Logs, log_id: int) -> None:
        self.logs = logs
        self.log_id = log_id
        #: The vehicle serves one LOG_REQUEST_DATA at a time (see Transfer).
        self.one_request = not logs.queues_requests

    def stream_from(self, offset: int) -> None:
        self.logs._request_data(self.log_id, offset, UINT32_MAX)

    def request_range(self, start: int, end: int) -> None:
        self.logs._request_data(self.log_id, start, end - start)


class _PacedLogDriver(_LogDataDriver):
    """The stream asked for in ranges of ``chunk`` bytes, the next one once most of the
    last has come, so that the stream runs on without a pause.

    A vehicle that answers a request to the end as fast as its loop can send (PX4: up to
    256 kB per pass) overflows a ground station's socket in bursts and loses much of
    them; ranges of about its pass arrive nearly whole (PX4's SITL at real time on a
    loaded machine: 0.3 MB/s asked to the end, 1.1–2.0 MB/s in ranges of 32–256 kB).
    """

    def __init__(self, logs: Logs, log_id: int, size: int, chunk: int) -> None:
        super().__init__(logs, log_id)
        self.size = size
        self.chunk = chunk
        self.asked = (0, 0)  # the range asked for last

    def stream_from(self, offset: int) -> None:
        self.asked = (offset, min(offset + self.chunk, self.size))
        self.logs._request_data(self.log_id, offset, self.asked[1] - offset)

    def on_tick(self, xfer: Transfer, now: float) -> None:
        start, end = self.asked
        if end >= self.size:
            return
        if sum(e - s for s, e in xfer.got.missing(start, end)) > (end - start) // 4:
            return  # most of it still on its way
        nxt = xfer.got.first_missing(end)  # what is held already is not asked again
        if nxt >= self.size:
            self.asked = (start, self.size)
            return
        self.stream_from(nxt)
        xfer.requests += 1
        xfer.last_stream = now


class _RangeDriver(_LogDataDriver):
    """LOG_REQUEST_DATA bounded to ``[.., end)``: a stretch of a log, not the rest of it."""

    def __init__(self, logs: Logs, log_id: int, end: int) -> None:
        super().__init__(logs, log_id)
        self.end = end

    def stream_from(self, offset: int) -> None:
        self.logs._request_data(self.log_id, offset, max(self.end - offset, 0))


class _OffsetSink:
    """Bytes ``[start, end)`` of a file, in memory."""

    def __init__(self, start: int, end: int) -> None:
        self.start = start
        self.data = bytearray(end - start)

    def write_at(self, offset: int, data: bytes) -> None:
        i = offset - self.start
        self.data[i : i + len(data)] = data


class Logs:
    """Onboard logs of one vehicle (``vehicle.logs``).

    Parameters
    ----------
    conn : MavConnection
        The link.
    telemetry : Telemetry
        Target ids and STATUSTEXTs (refusals).
    ftp : FtpClient, optional
        For downloads over MAVLink FTP.
    """

    def __init__(self, conn: MavConnection, telemetry: Telemetry, ftp: FtpClient | None) -> None:
        self.conn = conn
        self.tm = telemetry
        self.ftp = ftp
        self._xfer: Transfer | None = None
        self._xfer_id = -1
        self._ftp_names: dict[int, str] | None = None
        #: What ``method="auto"`` uses: "ftp" (when served, else the log protocol) or "log".
        self.auto_method = "ftp"
        #: The vehicle queues LOG_REQUEST_DATA ranges (hexa-sitl) rather than letting each
        #: new one replace the last (ArduPilot); the profile says which.
        self.queues_requests = True
        #: Where its FTP server keeps the logs: "numbered" (``/APM/LOGS/NNN.BIN``, the
        #: number the log's id) or "dated" (PX4: ``/log/DATE/TIME.ulg``, found by size).
        self.ftp_layout = "numbered"
        #: Bytes asked for per LOG_REQUEST_DATA while streaming (0: the rest of the log
        #: at once); the profile sets it (:class:`_PacedLogDriver`).
        self.request_chunk = 0
        conn.set_raw_handler(LOG_DATA_ID, self._on_log_data)

    # -- wire ------------------------------------------------------------------------

    def _request_data(self, log_id: int, ofs: int, count: int) -> None:
        tm = self.tm
        self.conn.send(
            M.MAVLink_log_request_data_message(
                tm.target_system, tm.target_component, log_id, ofs, count
            )
        )

    def _on_log_data(self, sysid: int, compid: int, payload: bytes) -> None:
        xfer = self._xfer
        if xfer is None or sysid != self.tm.target_system:
            return
        ofs, log_id, count = _LOG_DATA.unpack_from(payload)
        if log_id != self._xfer_id:
            return
        if count == 0:
            # The vehicle's end-of-file marker: short of the announced size is an error.
            xfer.file_ends_at(ofs)
            return
        xfer.feed(ofs, payload[7 : 7 + min(count, CHUNK)])

    def _refusal(self, seq: int) -> str:
        return "; ".join(t.text for t in self.tm.texts_since(seq) if "refused" in t.text.lower())

    # -- list ------------------------------------------------------------------------

    async def list(self, timeout: float = 3.0) -> list[LogEntry]:
        """Every onboard log, by id.

        Raises
        ------
        RefusedError
            When the vehicle refuses (e.g. while armed), with its reason.
        NoVehicleError
            When the list stays incomplete for ``timeout`` seconds.
        """
        tm = self.tm
        entries: dict[int, LogEntry] = {}
        total: list[int] = []
        event = asyncio.Event()

        def on_entry(m: Any) -> None:
            if m.get_srcSystem() != tm.target_system:
                return
            total[:] = [m.num_logs]
            if m.num_logs:
                entries[m.id] = LogEntry(m.id, m.size, m.time_utc, m.num_logs, m.last_log_num)
            event.set()

        sub = self.conn.subscribe(on_entry, ("LOG_ENTRY",))
        seq = tm.text_seq
        end = time.monotonic() + timeout
        try:
            # Asked again after each quiet 0.3 s until the time-out, not a fixed number of
            # times: over a lossy link to a slow vehicle four tries took 1.2 s of the 3.
            while time.monotonic() < end:
                self.conn.send(
                    M.MAVLink_log_request_list_message(
                        tm.target_system, tm.target_component, 0, 0xFFFF
                    )
                )
                while time.monotonic() < end:
                    event.clear()
                    if total and len(entries) >= total[0]:
                        return [entries[k] for k in sorted(entries)]
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(event.wait(), 0.3)
                    reason = self._refusal(seq)
                    if reason:
                        raise RefusedError(f"log list refused: {reason}")
                    if not event.is_set():
                        break  # quiet: ask again
        finally:
            sub.cancel()
        if total and len(entries) >= total[0]:
            return [entries[k] for k in sorted(entries)]
        raise NoVehicleError(
            f"log list incomplete after {timeout:g} s "
            f"({len(entries)} of {total[0] if total else '?'} entries)"
        )

    async def settled(
        self, log_id: int | None = None, quiet_s: float = 1.0, timeout: float = 30.0
    ) -> LogEntry:
        """The entry of log ``log_id`` (the newest when None) once its size has stopped
        changing for ``quiet_s`` of vehicle time.

        An autopilot may go on writing its log for a while after disarming (ArduCopter
        does); a download started earlier would end at a size the file no longer has.

        Raises
        ------
        NoVehicleError
            When it still grows after ``timeout`` wall seconds, or there is no log.
        """
        end = time.monotonic() + timeout
        last: LogEntry | None = None
        while True:
            try:
                entries = await self.list()
            except NoVehicleError:
                if time.monotonic() >= end:
                    raise
                entries = None  # busy finishing the log: ask again
            if entries is None:
                await asyncio.sleep(0.2)
                continue
            if not entries:
                raise NoVehicleError("the vehicle has no log")
            now = next((e for e in entries if e.id == log_id), None) if log_id is not None \
                else max(entries, key=lambda e: e.id)  # fmt: skip
            if now is None:
                raise UsageError(f"no log {log_id} on the vehicle")
            if last is not None and (now.id, now.size) == (last.id, last.size):
                return now
            if time.monotonic() >= end:
                raise NoVehicleError(f"log {now.id} still growing after {timeout:g} s")
            last = now
            try:
                await self.tm.sleep(quiet_s, timeout=max(end - time.monotonic(), 0.1))
            except TimeoutError:
                pass

    async def entry(self, log_id: int) -> LogEntry:
        """The LOG_ENTRY of ``log_id``.

        Raises
        ------
        UsageError
            When there is no such log.
        """
        for e in await self.list():
            if e.id == log_id:
                return e
        raise UsageError(f"no log {log_id} on the vehicle")

    # -- download --------------------------------------------------------------------

    async def _ftp_ulog_path(self, entry: LogEntry) -> str | None:
        """PX4's FTP path of the log ``entry`` describes: the ``.ulg`` under
        ``/log/<date>/`` of its size. PX4 numbers LOG_ENTRY ids in the order its directory
        scan met the files, which no listing reproduces; the size tells them apart (a
        second file of the same size is refused rather than guessed)."""
        assert self.ftp is not None
        try:
            days = [e.name for e in await self.ftp.list_dir(PX4_LOG_DIR) if e.kind == "D"]
        except (FtpError, NoVehicleError):
            return None
        found = []
        for day in days:
            with contextlib.suppress(FtpError, NoVehicleError):
                for e in await self.ftp.list_dir(f"{PX4_LOG_DIR}/{day}"):
                    if e.kind == "F" and e.name.endswith(".ulg") and e.size == entry.size:
                        found.append(f"{PX4_LOG_DIR}/{day}/{e.name}")
        return found[0] if len(found) == 1 else None

    async def _ftp_path(self, log_id: int, entry: LogEntry | None = None) -> str | None:
        """The FTP path of log ``log_id``, or None when logs are not served over FTP."""
        if self.ftp is None:
            return None
        if self.ftp_layout == "dated":
            return await self._ftp_ulog_path(entry or await self.entry(log_id))
        if self._ftp_names is not None and log_id not in self._ftp_names:
            # Listed before this log was written (a flight since, on the same link).
            self._ftp_names = None
        if self._ftp_names is None:
            self._ftp_names = {}
            for d in FTP_LOG_DIRS:
                try:
                    listing = await self.ftp.list_dir(d)
                except (FtpError, NoVehicleError):
                    continue
                for e in listing:
                    m = re.fullmatch(r"0*(\d+)\.BIN", e.name, re.IGNORECASE)
                    if e.kind == "F" and m:
                        self._ftp_names[int(m.group(1))] = f"{d}/{e.name}"
                break
        return self._ftp_names.get(log_id)

    async def download(
        self,
        log_id: int,
        path: str | os.PathLike,
        *,
        progress: ProgressCallback | None = None,
        method: str = "auto",
        resume: bool = True,
        entry: LogEntry | None = None,
        stall_timeout: float = 5.0,
    ) -> DownloadResult:
        """Download log ``log_id`` to ``path``.

        Parameters
        ----------
        progress : callable, optional
            Called with :class:`~hexagcs.link.transfer.Progress` (bytes, rate, time left).
        method : {"auto", "ftp", "log"}
            FTP burst reads when the vehicle serves logs over FTP, or the log protocol;
            "auto" is :attr:`auto_method`, which the autopilot's profile sets.
        resume : bool
            Continue a matching ``.part`` file left by an interrupted download.
        entry : LogEntry, optional
            The log's entry if already listed (saves a LOG_REQUEST_LIST).

        Raises
        ------
        RefusedError
            When the vehicle refuses (e.g. armed).
        FileFormatError
            When the file cannot be written or the size does not match.
        NoVehicleError
            When the transfer stalls.
        """
        if method not in METHODS:
            raise UsageError(f"method must be one of {', '.join(METHODS)}")
        if entry is None:
            entry = await self.entry(log_id)
        path = Path(path)
        auto = method == "auto"
        if auto:
            method = self.auto_method
        ftp_path = await self._ftp_path(log_id, entry) if method != "log" else None
        if method == "ftp" and ftp_path is None:
            raise RefusedError(f"log {log_id} is not served over MAVLink FTP")
        identity = {"log_id": log_id, "size": entry.size, "time_utc": entry.time_utc}
        part = PartFile(path, identity, resume)
        t0 = time.monotonic()
        used = "ftp" if ftp_path is not None else "log"
        try:
            if ftp_path is not None:
                requests = await self._download_ftp(ftp_path, entry, part, progress, stall_timeout)
            else:
                try:
                    requests = await self._download_log(
                        log_id, entry, part, progress, stall_timeout
                    )
                except NoVehicleError:
                    # "auto" chose the log protocol (the faster on this vehicle) and it
                    # stalled: what came stays in the part file, MAVFTP brings the rest.
                    fallback = await self._ftp_path(log_id, entry) if auto else None
                    if fallback is None:
                        raise
                    requests = await self._download_ftp(
                        fallback, entry, part, progress, stall_timeout
                    )
                    used = "log+ftp"
        except BaseException:
            part.abort()
            raise
        seconds = time.monotonic() - t0
        part.finish(entry.size)
        return DownloadResult(log_id, str(path), entry.size, seconds, used, part.resumed, requests)

    async def fetch_range(
        self, entry: LogEntry, start: int, end: int, *, stall_timeout: float = 5.0
    ) -> bytes:
        """Bytes ``[start, end)`` of the log ``entry`` describes, over the log protocol
        (LOG_REQUEST_DATA of that range only; lost chunks asked for again as in a download).

        Raises
        ------
        UsageError
            For a range outside the log.
        RefusedError, NoVehicleError
            As :meth:`download`.
        """
        if not 0 <= start <= end <= entry.size:
            raise UsageError(f"bytes {start}-{end} are not within log {entry.id} ({entry.size})")
        sink = _OffsetSink(start, end)
        if end == start:
            return bytes(sink.data)
        # Everything before the range counts as received: only the range is asked for.
        xfer = Transfer(end, sink, RangeSet([(0, start)]), stall_timeout=stall_timeout)
        await self._run_log_transfer(xfer, _RangeDriver(self, entry.id, end))
        return bytes(sink.data)

    async def _download_log(
        self,
        log_id: int,
        entry: LogEntry,
        part: PartFile,
        progress: ProgressCallback | None,
        stall_timeout: float,
    ) -> int:
        xfer = Transfer(entry.size, part, part.received, progress, stall_timeout=stall_timeout)
        driver = (
            _PacedLogDriver(self, log_id, entry.size, self.request_chunk)
            if self.request_chunk
            else _LogDataDriver(self, log_id)
        )
        await self._run_log_transfer(xfer, driver)
        return xfer.requests

    async def _run_log_transfer(self, xfer: Transfer, driver: _LogDataDriver) -> None:
        """Drive ``xfer`` over LOG_REQUEST_DATA, failing it on the vehicle's refusal."""
        seq = self.tm.text_seq
        self._xfer, self._xfer_id = xfer, driver.log_id

        def check_refusal(m: Any) -> None:
            reason = self._refusal(seq)
            if reason:
                xfer.fail(RefusedError(f"log download refused: {reason}"))

        sub = self.conn.subscribe(check_refusal, ("STATUSTEXT",))
        try:
            await xfer.run(driver)
        finally:
            sub.cancel()
            self._xfer = None
            self.conn.send(
                M.MAVLink_log_request_end_message(self.tm.target_system, self.tm.target_component)
            )

    async def _download_ftp(
        self,
        ftp_path: str,
        entry: LogEntry,
        part: PartFile,
        progress: ProgressCallback | None,
        stall_timeout: float,
    ) -> int:
        assert self.ftp is not None
        try:
            await self.ftp.read(ftp_path, part, part.received, progress, expected_size=entry.size)
        except FtpError as exc:
            raise RefusedError(f"{ftp_path}: {exc}") from exc
        return self.ftp.last_requests

    # -- erase -----------------------------------------------------------------------

    async def erase(self, timeout: float = 3.0) -> None:
        """Erase every onboard log (LOG_ERASE), confirmed by an empty list.

        Raises
        ------
        RefusedError
            When the vehicle refuses (e.g. armed) or the logs remain.
        """
        tm = self.tm
        seq = tm.text_seq
        for _ in range(3):
            self.conn.send(M.MAVLink_log_erase_message(tm.target_system, tm.target_component))
            with contextlib.suppress(TimeoutError):
                await tm.wait_for(lambda t: t.text_seq > seq, 1.0)
            reason = self._refusal(seq)
            if reason:
                raise RefusedError(f"log erase refused: {reason}")
            if not await self.list(timeout):
                self._ftp_names = None
                return
        raise RefusedError("log erase: the logs are still there")

    def close(self) -> None:
        self.conn.set_raw_handler(LOG_DATA_ID, None)
