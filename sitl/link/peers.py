"""Ground stations the vehicle talks to, and the counters of what they sent wrong.

Every UDP address that sends a valid packet becomes a :class:`Peer` with its own parser
(a half-received frame from one peer cannot corrupt another's), its own sequence numbers,
stream rates, parameter and log queues and FTP sessions, like one of ArduPilot's
serial ports. Addresses given with ``--out`` are peers from the start and never expire.

A ground station that exits says nothing, so peers are forgotten after
:data:`PEER_TIMEOUT_S` of silence, and when all :data:`MAX_PEERS` slots are taken a
newcomer that sends a valid MAVLink frame takes the slot of the peer silent longest
(:func:`eviction_victim`): nobody can keep ground stations out by holding slots. With
signing on, a peer that signed correctly is never replaced by one that did not.
"""

from __future__ import annotations

import socket
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from typing import Any

from sitl.link import mav

#: Largest datagram written: several frames are packed into one datagram (MAVLink parsers
#: take frames back to back) but kept under an Ethernet MTU to avoid IP fragmentation.
MAX_DATAGRAM = 1200

#: A peer that has said nothing for this long (wall seconds) is forgotten. Ground stations
#: send a heartbeat every second; longer than the ground-station failsafe's default 5 s,
#: so a peer is never forgotten while the vehicle still counts it as there.
PEER_TIMEOUT_S = 10.0

#: Most peers served at once; beyond that a newcomer replaces the longest-silent peer.
MAX_PEERS = 16


@dataclass
class Counters:
    """What the link received and rejected, for SYS_STATUS and ``docs/sitl.md``.

    Attributes
    ----------
    datagrams, packets : int
        UDP datagrams read and MAVLink frames decoded.
    bad_frames : int
        Frames the parser rejected: bad CRC, bad length, junk between frames.
    unknown_ids : int
        Frames with a valid layout but a message id the dialect does not know.
    sig_rejected : int
        Frames refused by signing: unsigned, wrongly signed or replayed.
    bad_values : int
        Messages refused for their content: non-finite or out-of-range values, wrong types.
    wrong_target : int
        Messages addressed to another system or component (ignored, not an error).
    not_my_gcs : int
        RC_CHANNELS_OVERRIDE and MANUAL_CONTROL refused because they came from a system
        other than the vehicle's ground station (``SYSID_MYGCS``).
    peer_refused : int
        Datagrams from new addresses dropped because every slot was taken and none could
        be given up (garbage from the newcomer, or only signed or ``--out`` peers left).
    peer_evicted : int
        Peers forgotten to give their slot to a newcomer (see :func:`eviction_victim`).
    handler_errors : int
        Exceptions caught while handling a message (the message is dropped).
    send_errors : int
        Datagrams the operating system refused to send.
    """

    datagrams: int = 0
    packets: int = 0
    bad_frames: int = 0
    unknown_ids: int = 0
    sig_rejected: int = 0
    bad_values: int = 0
    wrong_target: int = 0
    not_my_gcs: int = 0
    peer_refused: int = 0
    peer_evicted: int = 0
    handler_errors: int = 0
    send_errors: int = 0

    @property
    def rejected(self) -> int:
        """Every packet refused for being malformed, unauthenticated or out of range."""
        return (
            self.bad_frames
            + self.unknown_ids
            + self.sig_rejected
            + self.bad_values
            + self.handler_errors
            + self.peer_refused
            + self.not_my_gcs
        )

    def as_dict(self) -> dict[str, int]:
        """The counters by name (and ``rejected``), e.g. for a status line."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["rejected"] = self.rejected
        return out


@dataclass
class Peer:
    """One ground station (UDP address) and everything the link keeps for it.

    Parameters
    ----------
    addr : tuple
        ``(host, port)`` the peer sends from and is answered at.
    sock : socket.socket
        The vehicle's socket.
    counters : Counters
        Shared counters; send errors are added there.
    static : bool
        True for ``--out`` addresses: served without having spoken first, never dropped.
    """

    addr: tuple[str, int]
    sock: socket.socket
    counters: Counters
    static: bool = False
    rx: Any = field(default_factory=mav.new_rx)
    tx: Any = field(default_factory=mav.new_tx)
    valid: bool = False  # sent at least one valid packet (or static)
    signed_ok: bool = True  # the last message passed the signature check
    trusted: bool = False  # sent at least one correctly signed frame
    tokens: float = 0.0  # bulk packets it may be sent now (token bucket)
    rc_step: int = -1  # vehicle time_us of the control period its last override went to
    rc_held: list | None = None  # an override waiting for the next control period
    last_heard: float = 0.0  # wall clock (time.monotonic) of the last valid packet
    sysid: int = 255  # of the ground station, from its packets
    compid: int = 0
    streams: Any = None  # sitl.link.telemetry.Streams
    param_queue: deque = field(default_factory=deque)
    log_entries: deque = field(default_factory=deque)
    log_xfer: Any = None  # sitl.link.logs.Transfer
    ftp: dict = field(default_factory=dict)  # session id → sitl.link.ftp.Session
    ftp_bursts: deque = field(default_factory=deque)
    _out: list = field(default_factory=list)
    _out_len: int = 0

    def send(self, msg: Any) -> None:
        """Pack ``msg`` for this peer (own sequence numbers, signing) and queue it."""
        buf = msg.pack(self.tx)
        self.tx.seq = (self.tx.seq + 1) & 0xFF
        self.send_bytes(buf)

    def send_bytes(self, buf: bytes) -> None:
        """Queue one packed frame, writing the datagram out when it would grow too big."""
        if self._out_len + len(buf) > MAX_DATAGRAM:
            self.flush()
        self._out.append(buf)
        self._out_len += len(buf)

    def flush(self) -> None:
        """Write the queued frames as one datagram."""
        if not self._out:
            return
        data = b"".join(self._out)
        self._out.clear()
        self._out_len = 0
        try:
            self.sock.sendto(data, self.addr)
        except OSError:
            # A full socket buffer or an unreachable peer: drop, as a radio would.
            self.counters.send_errors += 1

    @property
    def busy(self) -> bool:
        """True while bulk data (parameters, log entries or data, FTP bursts) is pending."""
        return bool(self.param_queue or self.log_entries or self.log_xfer or self.ftp_bursts)


def eviction_victim(peers: Iterable[Peer], newcomer_trusted: bool, signing: bool) -> Peer | None:
    """The peer whose slot a newcomer takes when the table is full, or None.

    Peers that never sent a valid frame go first, then (with signing on) peers that never
    signed correctly, then the one silent longest. ``--out`` peers are never given up,
    and with signing on a newcomer that did not sign correctly may only replace peers
    that did not either.

    Parameters
    ----------
    peers : iterable of Peer
        The peers served now.
    newcomer_trusted : bool
        The newcomer's datagram carried a frame correctly signed with the vehicle's key.
    signing : bool
        Whether the vehicle has a signing key.
    """
    candidates = [p for p in peers if not p.static]
    if signing and not newcomer_trusted:
        candidates = [p for p in candidates if not p.trusted]
    if not candidates:
        return None
    return min(candidates, key=lambda p: (p.valid, signing and p.trusted, p.last_heard))
