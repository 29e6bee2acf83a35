"""One MAVLink connection: frames in and out, statistics, subscribers, waiting.

:class:`MavConnection` sits between a :mod:`~hexagcs.link.transport` and the protocol
services (telemetry, commands, parameters, logs, FTP). Received bytes are cut into
frames (:mod:`~hexagcs.link.frames`), counted per sender for packet loss from their
sequence numbers, written to the tlog, and either handed raw to a registered bulk
handler (LOG_DATA, FILE_TRANSFER_PROTOCOL) or decoded by pymavlink and passed to every
subscriber. Everything runs in event-loop callbacks: nothing here blocks.

With a signing key every frame sent is signed (:mod:`~hexagcs.link.signing`); the
signing of the vehicle's heartbeats is recorded so that :meth:`MavConnection.no_answer`
can tell "the vehicle ignores us for want of the right key" from "no vehicle".
"""

from __future__ import annotations

import asyncio
import collections
import logging
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from hexagcs.errors import HexaError, NoVehicleError, SigningError
from hexagcs.link import frames as fr
from hexagcs.link.mav import GCS_COMPID, GCS_SYSID, M
from hexagcs.link.signing import SigningState, new_link_id, now_timestamp
from hexagcs.link.transport import Transport
from hexagcs.tlog import TlogWriter

log = logging.getLogger(__name__)

Message = Any  # a pymavlink MAVLink_message
#: Frames whose signing tells how the vehicle signs: its heartbeat, and the answers to
#: our commands (so the state is current right after SETUP_SIGNING).
SIGNING_WITNESSES = frozenset({M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_COMMAND_ACK})
#: Messages that describe the vehicle's state at one moment, streamed at a fixed rate:
#: of several from one sender read at once, only the newest is decoded. Answers, text,
#: parameters, logs, transfers and heartbeats (also another ground station's) are always.
LATEST_ONLY = frozenset(
    getattr(M, f"MAVLINK_MSG_ID_{name}")
    for name in (
        "ATTITUDE",
        "ATTITUDE_QUATERNION",
        "ATTITUDE_TARGET",
        "ACTUATOR_CONTROL_TARGET",
        "ACTUATOR_OUTPUT_STATUS",
        "SCALED_IMU",
        "SCALED_IMU2",
        "SCALED_IMU3",
        "RAW_IMU",
        "HIGHRES_IMU",
        "LOCAL_POSITION_NED",
        "GLOBAL_POSITION_INT",
        "VFR_HUD",
        "RC_CHANNELS",
        "RC_CHANNELS_RAW",
        "SERVO_OUTPUT_RAW",
        "SYS_STATUS",
        "SYSTEM_TIME",
        "GPS_RAW_INT",
        "NAV_CONTROLLER_OUTPUT",
        "BATTERY_STATUS",
        "VIBRATION",
        "SCALED_PRESSURE",
        "ALTITUDE",
        "EXTENDED_SYS_STATE",
        "ESTIMATOR_STATUS",
        "ODOMETRY",
        "AHRS",
        "AHRS2",
        "EKF_STATUS_REPORT",
        "POWER_STATUS",
        "MEMINFO",
    )
)
Listener = Callable[[Message], None]
RawHandler = Callable[[int, int, bytes], None]  # (sysid, compid, padded payload)


@dataclass
class LinkStats:
    """What the connection received.

    Attributes
    ----------
    received : int
        Frames with a valid checksum.
    lost : int
        Frames missing from the senders' sequence numbers.
    bad : int
        Frames with a bad checksum or length, plus bytes of junk between frames.
    sent : int
        Frames sent.
    skipped : int
        Received state messages not decoded because a newer one of the same sender
        came in the same read (the ground station had fallen behind); part of
        ``received``.
    """

    received: int = 0
    lost: int = 0
    bad: int = 0
    sent: int = 0
    skipped: int = 0

    @property
    def loss_percent(self) -> float:
        """Lost frames as a percentage of those the senders sent."""
        total = self.received + self.lost
        return 100.0 * self.lost / total if total else 0.0


class Subscription:
    """Handle returned by :meth:`MavConnection.subscribe`; ``cancel()`` ends it."""

    def __init__(self, conn: MavConnection, types: frozenset[str] | None, cb: Listener) -> None:
        self._conn = conn
        self.types = types
        self.callback = cb

    def cancel(self) -> None:
        self._conn._remove(self)


class _Writer:
    """The file-like object pymavlink's ``MAVLink.send`` writes packed frames to."""

    def __init__(self, conn: MavConnection) -> None:
        self.conn = conn

    def write(self, buf: bytes) -> None:
        self.conn._write(bytes(buf))


class MavConnection:
    """Frames in and out of one transport.

    Parameters
    ----------
    source_system, source_component : int
        Our identity in packed frames.
    tlog : TlogWriter, optional
        Every frame sent and received is written there.
    signing_key : bytes, optional
        Sign every frame sent with this 32-byte key (see :meth:`sign_with`).
    """

    def __init__(
        self,
        source_system: int = GCS_SYSID,
        source_component: int = GCS_COMPID,
        tlog: TlogWriter | None = None,
        signing_key: bytes | None = None,
    ) -> None:
        self.mav = M.MAVLink(_Writer(self), srcSystem=source_system, srcComponent=source_component)
        self.signing = SigningState()
        self.sign_with(signing_key)
        self._rx = M.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.transport: Transport | None = None
        self.tlog = tlog
        self.stats = LinkStats()
        self._last_seq: dict[tuple[int, int], int] = {}
        self._by_type: dict[str, list[Subscription]] = {}
        self._all: list[Subscription] = []
        self._raw: dict[int, tuple[int, RawHandler]] = {}
        self._stream = bytearray()
        #: Frames received (decoded or not) by message id: what the vehicle streams, also
        #: where the ground station skipped stale ones.
        self.frame_counts: collections.Counter[int] = collections.Counter()
        self.last_rx_wall = 0.0  # time.monotonic() of the last valid frame

    # -- wiring ----------------------------------------------------------------------

    def attach(self, transport: Transport) -> None:
        """Send through ``transport`` from now on."""
        self.transport = transport

    def subscribe(self, callback: Listener, types: Iterable[str] | None = None) -> Subscription:
        """Call ``callback(msg)`` for every decoded message, or those of ``types``.

        Types are pymavlink names such as ``"ATTITUDE"``. Messages taken by a bulk
        handler (see :meth:`set_raw_handler`) are not decoded and not passed on.
        Callbacks run in the event loop and must return quickly.
        """
        sub = Subscription(self, frozenset(types) if types is not None else None, callback)
        if sub.types is None:
            self._all.append(sub)
        else:
            for t in sub.types:
                self._by_type.setdefault(t, []).append(sub)
        return sub

    def _remove(self, sub: Subscription) -> None:
        if sub.types is None:
            if sub in self._all:
                self._all.remove(sub)
            return
        for t in sub.types:
            subs = self._by_type.get(t, [])
            if sub in subs:
                subs.remove(sub)

    def sign_with(self, key: bytes | None, link_id: int | None = None) -> None:
        """Sign every frame sent from now on with ``key`` (None: send unsigned).

        ``link_id`` defaults to a random one, drawn once per connection.
        """
        if key is not None and len(key) != 32:
            raise ValueError("a MAVLink signing key has 32 bytes")
        sig = self.mav.signing
        if link_id is None:
            link_id = self.signing.link_id if self.signing.key is not None else new_link_id()
        sig.secret_key = key
        sig.sign_outgoing = key is not None
        sig.link_id = link_id & 0xFF
        sig.timestamp = max(sig.timestamp, now_timestamp())
        self.signing.key = key
        self.signing.link_id = sig.link_id
        self.signing.vehicle_key_matches = None

    def no_answer(self, what: str) -> HexaError:
        """The error for a request the vehicle did not answer.

        :class:`~hexagcs.errors.SigningError` when the vehicle signs its frames and we do
        not sign, or sign with another key: it ignored us. NoVehicleError otherwise.
        """
        why = self.signing.refusal()
        return NoVehicleError(what) if why is None else SigningError(f"{what}: {why}")

    def set_raw_handler(self, msgid: int, handler: RawHandler | None) -> None:
        """Hand frames of ``msgid`` to ``handler(sysid, compid, payload)`` undecoded.

        The checksum is checked; ``payload`` is zero-padded to the message's full length.
        None removes the handler.
        """
        if handler is None:
            self._raw.pop(msgid, None)
        else:
            self._raw[msgid] = (M.mavlink_map[msgid].unpacker.size, handler)

    # -- input -----------------------------------------------------------------------

    def feed(self, data: bytes, datagram: bool = True) -> None:
        """Process received bytes (the transport's ``on_data``)."""
        if datagram:
            self.feed_datagrams((data,))
            return
        self._stream += data
        frames, used, junk = fr.split(self._stream)
        buf = bytes(self._stream[:used])
        del self._stream[:used]
        if junk:
            self.stats.bad += 1
        if frames:
            self._process([(buf, frames)])

    def feed_datagrams(self, datagrams: Iterable[bytes]) -> None:
        """Process datagrams read in one go (the UDP transport drains its socket).

        Each holds whole frames only. Several datagrams at once mean the ground station
        fell behind the vehicle: of each sender's :data:`LATEST_ONLY` messages only the
        newest is decoded (see :meth:`_process`).
        """
        found = []
        for data in datagrams:
            frames, used, junk = fr.split(data)
            junk += len(data) - used
            if junk:
                self.stats.bad += 1
            if frames:
                found.append((data, frames))
        if found:
            self._process(found)

    @staticmethod
    def _superseded(found: list[tuple[bytes, list[fr.Frame]]]) -> set[tuple[int, int]]:
        """(datagram, frame) indices of state messages a newer one of the same sender
        follows in ``found``: they describe a moment already past."""
        newest: dict[tuple[int, int, int], tuple[int, int]] = {}
        old: set[tuple[int, int]] = set()
        for i, (_, frames) in enumerate(found):
            for j, f in enumerate(frames):
                if f.msgid in LATEST_ONLY:
                    key = (f.msgid, f.sysid, f.compid)
                    prev = newest.get(key)
                    if prev is not None:
                        old.add(prev)
                    newest[key] = (i, j)
        return old

    def _process(self, found: list[tuple[bytes, list[fr.Frame]]]) -> None:
        """Count, record, hand on or decode and dispatch the frames of ``found``.

        A vehicle far faster than real time (a SITL at ``--speedup max``) can send more
        than a loaded ground station decodes; the kernel then queues seconds of telemetry
        and every answer waits behind it. The frames of a state message that a newer one
        of the same sender follows in the same read are therefore recorded in the tlog and
        counted (``stats.skipped``) but not decoded: the backlog drains at a fraction of
        the cost, and what subscribers see is the vehicle's present.
        """
        if self.tlog is not None:
            for buf, frames in found:
                self.tlog.write_frames([bytes(buf[f.start : f.end]) for f in frames])
        old = self._superseded(found) if len(found) > 1 or len(found[0][1]) > 1 else ()
        now = time.monotonic()
        last_seq = self._last_seq
        stats = self.stats
        raw = self._raw
        counts = self.frame_counts
        for i, (buf, frames) in enumerate(found):
            for j, f in enumerate(frames):
                entry = raw.get(f.msgid)
                msg = None
                if old and (i, j) in old:
                    if not fr.crc_ok(buf, f):
                        stats.bad += 1
                        continue
                    stats.skipped += 1
                    payload = None
                elif entry is not None:
                    payload = fr.payload_v2(buf, f, entry[0])
                    if payload is None:
                        stats.bad += 1
                        continue
                else:
                    payload = None
                    try:
                        msg = self._rx.decode(bytearray(buf[f.start : f.end]))
                    except M.MAVError:
                        stats.bad += 1
                        continue
                    if f.msgid in SIGNING_WITNESSES and getattr(msg, "type", 0) != M.MAV_TYPE_GCS:
                        self._note_signing(buf[f.start : f.end])
                stats.received += 1
                counts[f.msgid] += 1
                key = (f.sysid, f.compid)
                prev = last_seq.get(key)
                if prev is not None:
                    stats.lost += (f.seq - prev - 1) & 0xFF
                last_seq[key] = f.seq
                self.last_rx_wall = now
                if msg is not None:
                    self._dispatch(msg)
                elif payload is not None:
                    try:
                        entry[1](f.sysid, f.compid, payload)
                    except Exception:
                        log.exception("bulk handler for message %d failed", f.msgid)

    def _note_signing(self, frame: bytes | bytearray) -> None:
        signed = frame[0] == fr.V2 and bool(frame[2] & fr.SIGNED)
        ts = self.signing.note_frame(frame, signed)
        if ts is not None and ts >= self.mav.signing.timestamp:
            # Follow the vehicle's clock: a vehicle that restarted with its replay floor
            # ahead of our wall clock takes our next frame instead of the one after it.
            self.mav.signing.timestamp = ts + 1

    def _dispatch(self, msg: Message) -> None:
        subs = self._by_type.get(msg.get_type())
        for sub in (*subs, *self._all) if subs else tuple(self._all):
            try:
                sub.callback(msg)
            except Exception:
                # A faulty subscriber must not stop the link.
                log.exception("subscriber failed on %s", msg.get_type())

    # -- output ----------------------------------------------------------------------

    def send(self, msg: Message) -> None:
        """Pack ``msg`` (our ids, next sequence number, signature) and send it."""
        sig = self.mav.signing
        if sig.sign_outgoing:
            # pymavlink counts the timestamp up by one per frame; keep it on the wall
            # clock so that a long session stays within the vehicle's one-minute window.
            now = now_timestamp()
            if now > sig.timestamp:
                sig.timestamp = now
        self.mav.send(msg)

    def _write(self, frame: bytes) -> None:
        self.stats.sent += 1
        if self.tlog is not None:
            self.tlog.write(frame)
        if self.transport is not None:
            self.transport.send(frame)

    # -- waiting ---------------------------------------------------------------------

    async def wait_message(
        self,
        predicate: Callable[[Message], bool] | None = None,
        timeout: float = 1.0,
        types: Iterable[str] | None = None,
    ) -> Message | None:
        """The next message (of ``types``) for which ``predicate`` holds, or None.

        Returns None when ``timeout`` seconds pass without one.
        """
        loop = asyncio.get_running_loop()
        fut: asyncio.Future = loop.create_future()

        def check(msg: Message) -> None:
            if fut.done():
                return
            if predicate is None or predicate(msg):
                fut.set_result(msg)

        sub = self.subscribe(check, types)
        try:
            return await asyncio.wait_for(fut, timeout)
        except TimeoutError:
            return None
        finally:
            sub.cancel()

    def close(self) -> None:
        """Close the transport and the tlog."""
        if self.transport is not None:
            self.transport.close()
        if self.tlog is not None:
            self.tlog.close()
