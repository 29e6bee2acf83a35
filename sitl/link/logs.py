"""The MAVLink log protocol over the vehicle's :class:`sitl.dataflash.LogStore`.

LOG_REQUEST_LIST queues one LOG_ENTRY per log (one entry with ``num_logs`` 0 when there
are none). LOG_REQUEST_DATA queues a byte range of one log, sent as LOG_DATA chunks of
90 bytes in paced bursts by the server; ``count`` 0xFFFFFFFF means to the end, and a
transfer that reaches the end on a whole chunk ends with a LOG_DATA of ``count`` 0 so the
client knows it is complete. A further request for the same log while a transfer runs
is served first (that is how a client fills the gaps left by lost packets) and the rest
continues afterwards; a request for another log replaces the transfer. LOG_ERASE deletes
every log; LOG_REQUEST_END stops the transfer.

The log being written is listed and served too, armed or not: a list or a data request
first hands the vehicle's buffered records to the file, so the entry's size and the
bytes served reach up to the request, and the size grows between requests. Only
LOG_ERASE is refused while armed (a STATUSTEXT says so). ArduPilot refuses all of these
while armed; a ground station that fetches a stretch of the flight it is flying needs
them.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any, BinaryIO

from sitl.link import mav
from sitl.link.mav import mavlink

M = mavlink

CHUNK = 90
TO_END = mav.UINT32_MAX
MAX_RANGES = 64  # pending gap requests kept per transfer


@dataclass
class Transfer:
    """An ongoing LOG_REQUEST_DATA transfer to one peer."""

    log_id: int
    fh: BinaryIO
    ranges: deque = field(default_factory=deque)  # [offset, end or None for EOF]

    def close(self) -> None:
        try:
            self.fh.close()
        except OSError:
            pass


class LogService:
    """Answers the log messages of every peer.

    Parameters
    ----------
    link : sitl.link.server.Server
        Gives ``vehicle``, ``counters`` and ``statustext``.
    """

    def __init__(self, link: Any) -> None:
        self.link = link

    @property
    def store(self) -> Any:
        return self.link.vehicle.log_store

    def handle(self, peer: Any, m: Any) -> None:
        """Handle one LOG_* message from ``peer``."""
        if not mav.targets_us(m.target_system, m.target_component):
            self.link.counters.wrong_target += 1
            return
        mid = m.get_msgId()
        if mid == M.MAVLINK_MSG_ID_LOG_REQUEST_LIST:
            self.link.vehicle.flush_log()
            self._list(peer, m.start, m.end)
        elif mid == M.MAVLINK_MSG_ID_LOG_REQUEST_DATA:
            self.link.vehicle.flush_log()
            self._request(peer, m.id, m.ofs, m.count)
        elif mid == M.MAVLINK_MSG_ID_LOG_REQUEST_END:
            self.stop(peer)
        elif mid == M.MAVLINK_MSG_ID_LOG_ERASE:
            if self.link.vehicle.armed:
                self.link.statustext("Log erase refused: disarm first", mav.SEV_WARNING, peer)
                return
            self._erase()

    def _list(self, peer: Any, start: int, end: int) -> None:
        logs = self.store.list() if self.store is not None else []
        last = logs[-1][0] if logs else 0
        peer.log_entries.clear()
        if not logs:
            peer.log_entries.append(M.MAVLink_log_entry_message(0, 0, 0, 0, 0))
            return
        for log_id, size, mtime in logs:
            if start <= log_id <= end:
                peer.log_entries.append(
                    M.MAVLink_log_entry_message(
                        log_id, len(logs), last, int(mtime) & 0xFFFFFFFF, size & 0xFFFFFFFF
                    )
                )

    def _request(self, peer: Any, log_id: int, ofs: int, count: int) -> None:
        xfer = peer.log_xfer
        if xfer is None or xfer.log_id != log_id:
            self.stop(peer)
            try:
                if self.store is None:
                    raise FileNotFoundError(log_id)
                fh = open(self.store.path(log_id), "rb")
            except (OSError, ValueError):
                self.link.counters.bad_values += 1
                self.link.statustext(f"Log {log_id} not found", mav.SEV_WARNING, peer)
                return
            xfer = peer.log_xfer = Transfer(log_id, fh)
        end = None if count == TO_END else ofs + count
        if end is None:
            # A fresh "to the end" request supersedes an earlier one.
            xfer.ranges = deque(r for r in xfer.ranges if r[1] is not None)
        xfer.ranges.appendleft([ofs, end])
        while len(xfer.ranges) > MAX_RANGES:
            xfer.ranges.pop()

    def stop(self, peer: Any) -> None:
        """End ``peer``'s transfer, if any."""
        if peer.log_xfer is not None:
            peer.log_xfer.close()
            peer.log_xfer = None

    def _erase(self) -> None:
        for peer in self.link.peers.values():
            self.stop(peer)
        if self.store is None:
            return
        try:
            self.store.erase_all()
        except (RuntimeError, OSError) as exc:
            self.link.statustext(f"Log erase refused: {exc}", mav.SEV_WARNING)
            return
        self.link.statustext("Logs erased", mav.SEV_INFO)

    def service(self, peer: Any, budget: int) -> int:
        """Send up to ``budget`` queued LOG_ENTRY / LOG_DATA messages; returns how many."""
        n = 0
        while peer.log_entries and n < budget:
            peer.send(peer.log_entries.popleft())
            n += 1
        xfer = peer.log_xfer
        if xfer is None:
            return n
        send = peer.send
        msg_cls = M.MAVLink_log_data_message
        try:
            while n < budget and xfer.ranges:
                rng = xfer.ranges[0]
                ofs, end = rng
                want = CHUNK if end is None else min(CHUNK, end - ofs)
                if want <= 0:
                    xfer.ranges.popleft()
                    continue
                xfer.fh.seek(ofs)
                data = xfer.fh.read(want)
                if not data:
                    if end is None or ofs == 0:
                        # At the end: an empty chunk tells the client it has it all.
                        send(msg_cls(xfer.log_id, ofs, 0, bytes(CHUNK)))
                        n += 1
                    xfer.ranges.popleft()
                    continue
                count = len(data)
                send(msg_cls(xfer.log_id, ofs, count, data.ljust(CHUNK, b"\0")))
                n += 1
                rng[0] = ofs + count
                if count < want:
                    xfer.ranges.popleft()  # end of file inside this chunk
        except OSError:
            self.link.statustext(f"Log {xfer.log_id} read failed", mav.SEV_ERROR, peer)
            self.stop(peer)
            return n
        if not xfer.ranges:
            self.stop(peer)
        return n
