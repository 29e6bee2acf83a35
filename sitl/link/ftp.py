"""MAVLink FTP (FILE_TRANSFER_PROTOCOL), read-only, as ArduPilot serves it.

The virtual file system has ``@PARAM/param.pck`` (the packed parameters of
:func:`sitl.link.params.pack_params`; ``?withdefaults=1`` adds defaults, ``start=`` and
``count=`` select a slice) and the onboard logs under ``/APM/LOGS/`` (also reachable as
``logs/``, ArduPilot SITL's directory). Supported opcodes: TerminateSession,
ResetSessions, ListDirectory, OpenFileRO, ReadFile, BurstReadFile and CalcFileCRC32;
every other opcode is answered at once with a NAK (UnknownCommand), so a client never
waits for a time-out. Sessions are numbered by the client (the session byte of its
OpenFileRO) and kept per peer. A burst read sends up to :data:`BURST_PACKETS` packets,
paced by the server, the last one flagged ``burst_complete``; the end of the file is a
short packet or a NAK EndOfFile.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs

from sitl.link import mav
from sitl.link.mav import mavlink
from sitl.link.params import pack_params

M = mavlink

OP_NONE = 0
OP_TERMINATE = 1
OP_RESET = 2
OP_LIST = 3
OP_OPEN_RO = 4
OP_READ = 5
OP_CRC32 = 14
OP_BURST = 15
OP_ACK = 128
OP_NAK = 129

ERR_FAIL = 1
ERR_INVALID_SIZE = 3
ERR_INVALID_SESSION = 4
ERR_NO_SESSIONS = 5
ERR_EOF = 6
ERR_UNKNOWN = 7
ERR_NOT_FOUND = 10

HDR = struct.Struct("<HBBBBBBI")
HDR_LEN = HDR.size  # 12
MAX_DATA = 239
MAX_SESSIONS = 8  # per peer
BURST_PACKETS = 128

LOG_DIRS = ("APM/LOGS", "logs")


@dataclass
class Session:
    """An open read-only file."""

    data: bytes | None  # whole content (generated files)
    path: Any = None  # or a file on disk, read on demand
    size: int = 0

    def read(self, offset: int, size: int) -> bytes:
        if self.data is not None:
            return self.data[offset : offset + size]
        with open(self.path, "rb") as fh:
            fh.seek(offset)
            return fh.read(size)


@dataclass
class Burst:
    """A burst read being sent."""

    session: int
    offset: int
    seq: int
    max_read: int
    left: int
    target: tuple[int, int]


def _norm(path: str) -> tuple[str, dict[str, list[str]]]:
    path, _, query = path.strip().partition("?")
    return path.strip("/"), parse_qs(query)


class FtpService:
    """Answers FILE_TRANSFER_PROTOCOL requests of every peer.

    Parameters
    ----------
    link : sitl.link.server.Server
        Gives ``vehicle`` and ``counters``.
    """

    def __init__(self, link: Any) -> None:
        self.link = link

    # -- file system -----------------------------------------------------------------

    def _listing(self, path: str) -> list[bytes] | None:
        store = self.link.vehicle.log_store
        if path == "":
            return [b"D@PARAM", b"DAPM"]
        if path == "@PARAM":
            size = len(pack_params(self.link.vehicle.params))
            return [b"Fparam.pck\t%d" % size]
        if path == "APM":
            return [b"DLOGS"]
        if path in LOG_DIRS:
            if store is None:
                return []
            out = [b"F%s\t%d" % (store.path(i).name.encode(), s) for i, s, _ in store.list()]
            last = store.directory / "LASTLOG.TXT"
            if last.exists():
                out.append(b"FLASTLOG.TXT\t%d" % last.stat().st_size)
            return out
        return None

    def _open(self, raw: str) -> Session | None:
        path, query = _norm(raw)
        if path == "@PARAM/param.pck":

            def num(key: str, default: int | None) -> int | None:
                try:
                    return int(query[key][0])
                except (KeyError, ValueError, IndexError):
                    return default

            data = pack_params(
                self.link.vehicle.params,
                with_defaults=bool(num("withdefaults", 0)),
                start=max(num("start", 0) or 0, 0),
                count=num("count", None),
            )
            return Session(data=data, size=len(data))
        head, _, name = path.rpartition("/")
        store = self.link.vehicle.log_store
        if store and head in LOG_DIRS and name and not name.startswith("."):
            f = store.directory / name
            if f.is_file():
                return Session(data=None, path=f, size=f.stat().st_size)
        return None

    # -- protocol --------------------------------------------------------------------

    def handle(self, peer: Any, m: Any) -> None:
        """Handle one FILE_TRANSFER_PROTOCOL message from ``peer``."""
        if not mav.targets_us(m.target_system, m.target_component):
            self.link.counters.wrong_target += 1
            return
        payload = bytes(m.payload)
        if len(payload) < HDR_LEN:
            payload = payload.ljust(HDR_LEN, b"\0")
        seq, session, opcode, size, _, _, _, offset = HDR.unpack_from(payload)
        data = payload[HDR_LEN : HDR_LEN + min(size, MAX_DATA)]
        target = (m.get_srcSystem(), m.get_srcComponent())
        req = (seq, session, opcode, offset, target)

        if opcode == OP_TERMINATE:
            peer.ftp.pop(session, None)
            self._drop_bursts(peer, session)
            self._reply(peer, req, OP_ACK)
        elif opcode == OP_RESET:
            peer.ftp.clear()
            peer.ftp_bursts.clear()
            self._reply(peer, req, OP_ACK)
        elif opcode == OP_LIST:
            self._list(peer, req, data)
        elif opcode == OP_OPEN_RO:
            self._open_ro(peer, req, data)
        elif opcode in (OP_READ, OP_BURST, OP_CRC32):
            sess = peer.ftp.get(session)
            if sess is None:
                self._nak(peer, req, ERR_INVALID_SESSION)
            elif opcode == OP_READ:
                chunk = (
                    sess.read(offset, min(size or MAX_DATA, MAX_DATA))
                    if offset < sess.size
                    else b""
                )
                if chunk:
                    self._reply(peer, req, OP_ACK, chunk, offset=offset)
                else:
                    self._nak(peer, req, ERR_EOF)
            elif opcode == OP_CRC32:
                crc = zlib.crc32(sess.read(0, sess.size)) if sess.size else 0
                self._reply(peer, req, OP_ACK, struct.pack("<I", crc))
            else:
                self._drop_bursts(peer, session)
                max_read = min(size or MAX_DATA, MAX_DATA)
                peer.ftp_bursts.append(Burst(session, offset, seq, max_read, BURST_PACKETS, target))
        else:
            self._nak(peer, req, ERR_UNKNOWN)

    def _drop_bursts(self, peer: Any, session: int) -> None:
        if peer.ftp_bursts:
            kept = [b for b in peer.ftp_bursts if b.session != session]
            peer.ftp_bursts.clear()
            peer.ftp_bursts.extend(kept)

    def _list(self, peer: Any, req: tuple, data: bytes) -> None:
        path, _ = _norm(data.split(b"\0", 1)[0].decode("ascii", errors="replace"))
        entries = self._listing(path)
        if entries is None:
            self._nak(peer, req, ERR_NOT_FOUND)
            return
        start = req[3]
        if start >= len(entries):
            self._nak(peer, req, ERR_EOF)
            return
        out = b""
        for e in entries[start:]:
            if len(out) + len(e) + 1 > MAX_DATA:
                break
            out += e + b"\0"
        self._reply(peer, req, OP_ACK, out, offset=start)

    def _open_ro(self, peer: Any, req: tuple, data: bytes) -> None:
        session = req[1]
        if session in peer.ftp:
            self._nak(peer, req, ERR_FAIL)
            return
        if len(peer.ftp) >= MAX_SESSIONS:
            self._nak(peer, req, ERR_NO_SESSIONS)
            return
        name = data.split(b"\0", 1)[0].decode("ascii", errors="replace")
        try:
            sess = self._open(name)
        except OSError:
            sess = None
        if sess is None:
            self._nak(peer, req, ERR_NOT_FOUND)
            return
        peer.ftp[session] = sess
        self._reply(peer, req, OP_ACK, struct.pack("<I", sess.size))

    def _reply(
        self,
        peer: Any,
        req: tuple,
        opcode: int,
        data: bytes = b"",
        offset: int = 0,
        seq_add: int = 1,
        burst_complete: int = 0,
    ) -> None:
        seq, session, req_opcode, _, target = req
        hdr = HDR.pack(
            (seq + seq_add) & 0xFFFF,
            session,
            opcode,
            len(data),
            req_opcode,
            burst_complete,
            0,
            offset,
        )
        payload = (hdr + data).ljust(HDR_LEN + MAX_DATA, b"\0")
        peer.send(M.MAVLink_file_transfer_protocol_message(0, target[0], target[1], payload))

    def _nak(self, peer: Any, req: tuple, err: int, offset: int = 0, **kw: Any) -> None:
        self._reply(peer, req, OP_NAK, bytes([err]), offset=offset, **kw)

    def service(self, peer: Any, budget: int) -> int:
        """Send up to ``budget`` packets of pending burst reads; returns how many."""
        n = 0
        while peer.ftp_bursts and n < budget:
            b = peer.ftp_bursts[0]
            sess = peer.ftp.get(b.session)
            if sess is None:
                peer.ftp_bursts.popleft()
                continue
            req = (b.seq, b.session, OP_BURST, b.offset, b.target)
            seq_add = 1 + BURST_PACKETS - b.left
            try:
                chunk = sess.read(b.offset, b.max_read) if b.offset < sess.size else b""
            except OSError:
                chunk = b""
            n += 1
            if not chunk:
                self._nak(peer, req, ERR_EOF, offset=b.offset, seq_add=seq_add, burst_complete=1)
                peer.ftp_bursts.popleft()
                continue
            b.left -= 1
            last = b.left == 0 or len(chunk) < b.max_read
            self._reply(
                peer,
                req,
                OP_ACK,
                chunk,
                offset=b.offset,
                seq_add=seq_add,
                burst_complete=int(last),
            )
            b.offset += len(chunk)
            if last:
                peer.ftp_bursts.popleft()
        return n
