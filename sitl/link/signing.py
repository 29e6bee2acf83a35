"""MAVLink 2 signing: the key store and the check of incoming packets.

A signed frame ends with 13 bytes: link id, a 48-bit timestamp in units of 10 µs since
2015-01-01 and the first 6 bytes of SHA-256(key + frame up to the timestamp). Once a key
is set (``SETUP_SIGNING`` or ``--signing-key-file``) every outgoing frame is signed and
incoming frames that would change the vehicle must carry a valid signature with a
timestamp newer than the last one seen from the same (link, system, component) stream;
a stream appearing for the first time may be at most one minute behind the vehicle's
clock. The check is done here rather than in pymavlink's parser so that each kind of
rejection can be counted and a frame with a bad signature cannot move a stream's
timestamp forward.

Replays across restarts: the newest timestamp accepted is kept in ``signing.json`` and,
after a restart, nothing at or below it is accepted. The file is written *before* a
frame newer than what it holds is accepted, with :data:`LEASE` to spare, so that even a
vehicle killed without closing never forgets a timestamp it accepted; a clean stop
writes the exact value. ArduPilot keeps one timestamp in storage for the same purpose
(saved every 30 s, restored one minute ahead).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import time
from pathlib import Path

from sitl.fileio import atomic_write_text
from sitl.link.mav import mavlink

M = mavlink

EPOCH_2015 = 1420070400  # 2015-01-01T00:00:00Z in Unix seconds
NEW_STREAM_SLACK = 60 * 100_000  # one minute in 10 µs units
SIGNATURE_LEN = 13
TIMESTAMP_MAX = (1 << 48) - 1  # the signature carries 48 bits

#: How far past the newest accepted timestamp ``signing.json`` promises to refuse after
#: an unclean stop (2 s in 10 µs units): the file is rewritten once per LEASE of
#: timestamps while signed frames come in. A ground station whose clock is behind the
#: floor after a crash catches up from the vehicle's own signed frames, which start
#: above it.
LEASE = 2 * 100_000

#: Streams remembered at once; the oldest is forgotten beyond, and the floor rises to it.
MAX_STREAMS = 256

#: Messages accepted without a valid signature while signing is on: they only read state
#: or announce a peer. A ground station's HEARTBEAT is accepted to find the peer, but
#: only a signed one feeds the ground-station failsafe.
UNSIGNED_OK = frozenset(
    {
        M.MAVLINK_MSG_ID_HEARTBEAT,
        M.MAVLINK_MSG_ID_RADIO_STATUS,
        M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
        M.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
        M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM,
        M.MAVLINK_MSG_ID_LOG_REQUEST_LIST,
        M.MAVLINK_MSG_ID_LOG_REQUEST_DATA,
        M.MAVLINK_MSG_ID_LOG_REQUEST_END,
        M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL,
    }
)


def now_timestamp() -> int:
    """The signing clock: 10 µs units since 2015-01-01 from the system clock."""
    return int((time.time() - EPOCH_2015) * 100_000)


def signed_with(key: bytes, frame: bytes | bytearray) -> bool:
    """Whether the signed ``frame`` (whole, as received) carries a signature made with ``key``."""
    if len(frame) < SIGNATURE_LEN + 12:
        return False
    expect = hashlib.sha256(key + bytes(frame[:-6])).digest()[:6]
    return hmac.compare_digest(expect, bytes(frame[-6:]))


def signature_timestamp(frame: bytes | bytearray) -> int:
    """The 48-bit timestamp of a signed frame."""
    return int.from_bytes(frame[-12:-6], "little")


def key_from_text(data: bytes) -> bytes:
    """A 32-byte key from a key file.

    64 hexadecimal digits are the key itself, 32 raw bytes too; anything else is a
    passphrase hashed with SHA-256, as MAVProxy's ``signing setup PASSPHRASE`` does.
    """
    text = data.strip()
    try:
        if len(text) == 64:
            return bytes.fromhex(text.decode("ascii"))
    except (ValueError, UnicodeDecodeError):
        pass
    if len(data) == 32:
        return bytes(data)
    if not text:
        raise ValueError("empty signing key file")
    return hashlib.sha256(text).digest()


class Signing:
    """The vehicle's signing key, clock and per-stream timestamps.

    Parameters
    ----------
    path : Path or None
        Where the key, the clock and the newest accepted timestamp persist
        (``signing.json`` in the state directory); None keeps them in memory.

    Attributes
    ----------
    floor : int
        Timestamps at or below it are refused from every stream: what was accepted
        before the restart (or by a stream forgotten since).
    newest : int
        Newest timestamp accepted (at least ``floor``).
    """

    def __init__(self, path: Path | None = None) -> None:
        self.path = path
        self.key: bytes | None = None
        self.timestamp = now_timestamp()
        self.streams: dict[tuple[int, int, int], int] = {}
        self.floor = 0
        self.newest = 0
        self._stored = 0  # the "accepted" value in the file: no accepted timestamp exceeds it
        self.load_error: str | None = None
        self.save_error: str | None = None
        if path is not None and path.exists():
            try:
                data = json.loads(path.read_text())
                key = bytes.fromhex(data["key"])
                if len(key) != 32:
                    raise ValueError("key is not 32 bytes")
                clock = int(data.get("timestamp", 0))
                # Files written before "accepted" existed: their clock bounds what was seen.
                accepted = int(data.get("accepted", clock))
            except (OSError, ValueError, KeyError, TypeError) as exc:
                self.load_error = f"signing file {path.name} unreadable ({exc}); signing off"
            else:
                self.key = key
                # Our own frames start above the floor: a ground station that follows
                # the vehicle's clock (pymavlink, hexagcs) is then accepted at once.
                self.timestamp = max(self.timestamp, clock, accepted + 1)
                self.floor = self.newest = self._stored = accepted

    @property
    def enabled(self) -> bool:
        return self.key is not None

    def set_key(self, key: bytes | None, timestamp: int = 0, persist: bool = True) -> None:
        """Set (or with None / all zeros, remove) the key; the clock never goes back.

        Setting the key already in use keeps the replay state; a new key starts afresh
        (frames signed with the old one fail its check anyway).
        """
        if key is not None and not any(key):
            key = None
        if key != self.key:
            self.streams.clear()
            self.floor = self.newest = self._stored = 0
        self.key = key
        self.timestamp = max(self.timestamp, int(timestamp), now_timestamp())
        if persist:
            self.save()

    def save(self, accepted: int | None = None) -> None:
        """Persist the key, the clock and ``accepted`` (default: the newest accepted).

        The file is removed when signing is off.
        """
        if self.path is None:
            return
        if self.key is None:
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
            return
        accepted = self.newest if accepted is None else accepted
        record = {"key": self.key.hex(), "timestamp": self.timestamp, "accepted": accepted}
        atomic_write_text(self.path, json.dumps(record) + "\n")
        self._stored = accepted

    def tick(self) -> None:
        """Advance the clock to the system time (called once per loop iteration)."""
        now = now_timestamp()
        if now > self.timestamp:
            self.timestamp = now

    def authentic(self, frame: bytes | bytearray, signed: bool) -> bool:
        """Whether ``frame`` carries a signature made with the key (timestamp not checked)."""
        return self.key is not None and signed and signed_with(self.key, frame)

    def check(self, frame: bytes | bytearray, sysid: int, compid: int, signed: bool) -> str:
        """Check the signature of one frame: ``ok``, ``unsigned``, ``bad`` or ``replay``.

        Parameters
        ----------
        frame : bytes
            The whole frame as received (pymavlink's ``msg._msgbuf``).
        sysid, compid : int
            Its source system and component.
        signed : bool
            Whether the header's incompat flags say it is signed.
        """
        if self.key is None:
            return "ok"
        if not signed or len(frame) < SIGNATURE_LEN + 12:
            return "unsigned"
        if not self.authentic(frame, signed):
            return "bad"
        link_id = frame[-13]
        ts = signature_timestamp(frame)
        if ts <= self.floor:
            return "replay"
        stream = (link_id, sysid, compid)
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                return "replay"
        elif ts + NEW_STREAM_SLACK < self.timestamp:
            return "replay"
        if ts > self._stored:
            self._extend_lease(ts)
        if last is None and len(self.streams) >= MAX_STREAMS:
            oldest = min(self.streams, key=self.streams.__getitem__)
            self.floor = max(self.floor, self.streams.pop(oldest))
        self.streams[stream] = ts
        self.newest = max(self.newest, ts)
        if ts > self.timestamp:
            self.timestamp = ts
        return "ok"

    def _extend_lease(self, ts: int) -> None:
        # Written before the frame is accepted: after a crash, the file still refuses it.
        try:
            self.save(min(ts + LEASE, TIMESTAMP_MAX))
        except OSError as exc:
            # A full disk must not lock every ground station out; say so once.
            if self.save_error is None:
                self.save_error = f"signing file not written ({exc})"

    def close(self) -> None:
        """Persist the exact newest timestamp (a clean stop needs no lease)."""
        if self.key is None:
            return
        self.tick()
        self.save()

    def configure_tx(self, tx: mavlink.MAVLink, link_id: int = 0) -> None:
        """Make a peer's sender sign (or stop signing) with the current key and clock."""
        sig = tx.signing
        sig.secret_key = self.key
        sig.sign_outgoing = self.key is not None
        sig.link_id = link_id & 0xFF
        sig.timestamp = max(sig.timestamp, self.timestamp)
