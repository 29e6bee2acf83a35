"""The SITL main loop: datagrams in, one control period, telemetry and bulk data out.

Each iteration reads the pending datagrams (at most :data:`MAX_DATAGRAMS` so that a flood
cannot starve the simulation), parses them with the sending peer's own parser, handles
the messages, advances the vehicle one control period, sends the telemetry that is due
in simulation time and a paced share of the bulk transfers (parameter lists, log
entries and data, FTP bursts). With a finite ``speedup`` it then waits, still serving
input and bulk data, until the wall clock has caught up with ``sim time / speedup``;
without one it never waits.
"""

from __future__ import annotations

import select
import socket
import sys
import time
from collections.abc import Callable, Iterable
from typing import Any

from sitl.link import mav, telemetry
from sitl.link.commands import CommandService
from sitl.link.ftp import FtpService
from sitl.link.logs import LogService
from sitl.link.mav import mavlink
from sitl.link.params import ParamService
from sitl.link.peers import MAX_PEERS, PEER_TIMEOUT_S, Counters, Peer, eviction_victim
from sitl.link.signing import TIMESTAMP_MAX, UNSIGNED_OK, Signing

M = mavlink

MAX_DATAGRAMS = 256  # read per iteration at most
BULK_RATE = 25_000.0  # bulk packets per wall second and peer
BULK_BURST = 400  # most bulk packets per peer in one go (fits a default receive buffer)
MAX_LAG_S = 0.02  # wall seconds behind schedule after which pacing stops catching up
MAX_LAG_STEPS = 2  # ... or this many control periods, whichever is shorter
SOCK_BUF = 1 << 20
NEW_PEER_GRACE_S = 5.0  # an address that sent only garbage is forgotten after this
EVICTION_NOTE_S = 1.0  # at most one line a second about replaced peers (--verbose)


class Server:
    """The MAVLink side of one simulated vehicle.

    Parameters
    ----------
    vehicle : sitl.vehicle.Vehicle
        The vehicle served.
    listen : tuple
        ``(host, port)`` of the UDP socket; every address that sends to it is answered.
    outs : iterable of tuple
        Further ``(host, port)`` ground stations sent to from the start (``--out``).
    speedup : float or None
        Simulation time per wall time; None runs as fast as possible.
    signing : Signing, optional
        Key store; signing is off without one.
    bulk_rate : float
        Bulk packets (PARAM_VALUE, LOG_DATA, FTP) per wall second and peer.
    notices : iterable of (severity, text)
        Sent as STATUSTEXT to every peer when it first appears (e.g. a corrupt
        parameter file found at start).
    echo : callable, optional
        Called with ``(severity, text)`` for every STATUSTEXT (e.g. print to stderr).
    """

    def __init__(
        self,
        vehicle: Any,
        listen: tuple[str, int] = ("127.0.0.1", 14560),
        outs: Iterable[tuple[str, int]] = (),
        speedup: float | None = 1.0,
        signing: Signing | None = None,
        bulk_rate: float = BULK_RATE,
        notices: Iterable[tuple[int, str]] = (),
        echo: Callable[[int, str], None] | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.speedup = speedup
        self.signing = signing if signing is not None else Signing(None)
        self.bulk_rate = float(bulk_rate)
        self.notices = list(notices)
        self.echo = echo
        self.counters = Counters()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, opt, SOCK_BUF)
            except OSError:
                pass
        self.sock.bind(listen)
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.peers: dict[tuple[str, int], Peer] = {}
        self._link_ids = 0
        self._text_id = 0
        self._last_eviction_note = -EVICTION_NOTE_S
        self._told_save_error = False
        self.builder = telemetry.Builder(vehicle, self.counters)
        self.params = ParamService(self)
        self.logs = LogService(self)
        self.ftp = FtpService(self)
        self.commands = CommandService(self)
        vehicle.on_message = self._vehicle_message
        vehicle.wall_clock = time.monotonic
        self.running = False
        self._dispatch: dict[int, Callable[[Peer, Any], None]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self.params.handle,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self.params.handle,
            M.MAVLINK_MSG_ID_PARAM_SET: self.params.handle,
            M.MAVLINK_MSG_ID_COMMAND_LONG: self.commands.handle_command,
            M.MAVLINK_MSG_ID_COMMAND_INT: self.commands.handle_command,
            M.MAVLINK_MSG_ID_SET_MODE: self.commands.handle_set_mode,
            M.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE: self.commands.handle_rc_override,
            M.MAVLINK_MSG_ID_MANUAL_CONTROL: self.commands.handle_manual_control,
            M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._request_data_stream,
            M.MAVLINK_MSG_ID_LOG_REQUEST_LIST: self.logs.handle,
            M.MAVLINK_MSG_ID_LOG_REQUEST_DATA: self.logs.handle,
            M.MAVLINK_MSG_ID_LOG_REQUEST_END: self.logs.handle,
            M.MAVLINK_MSG_ID_LOG_ERASE: self.logs.handle,
            M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self.ftp.handle,
            M.MAVLINK_MSG_ID_SETUP_SIGNING: self._setup_signing,
        }
        self._last_bulk = time.monotonic()
        self._last_house = self._last_bulk
        for addr in outs:
            self._add_peer(addr, static=True)

    # -- peers -----------------------------------------------------------------------

    def _add_peer(self, addr: tuple[str, int], static: bool = False) -> Peer | None:
        if len(self.peers) >= MAX_PEERS:
            return None
        peer = Peer(addr, self.sock, self.counters, static=static)
        peer.valid = static
        peer.last_heard = time.monotonic()
        peer.streams = telemetry.Streams(self.vehicle.time_us)
        peer.tokens = float(BULK_BURST)
        self.signing.configure_tx(peer.tx, self._link_ids)
        self._link_ids += 1
        self.peers[addr] = peer
        if static:
            self._greet(peer)
        return peer

    def _greet(self, peer: Peer) -> None:
        peer.valid = True
        for severity, text in self.notices:
            for msg in telemetry.statustext(severity, text, self._next_text_id()):
                peer.send(msg)

    def _drop_peer(self, peer: Peer) -> None:
        self.logs.stop(peer)
        del self.peers[peer.addr]

    def _expire_peers(self, now: float) -> None:
        for peer in list(self.peers.values()):
            if peer.static:
                continue
            silent = now - peer.last_heard
            if silent > PEER_TIMEOUT_S or (not peer.valid and silent > NEW_PEER_GRACE_S):
                self._drop_peer(peer)

    def _admit(self, addr: tuple[str, int], data: bytes) -> Peer | None:
        """A peer for a new address: a free slot, or the slot of a peer given up for it."""
        if len(self.peers) < MAX_PEERS:
            return self._add_peer(addr)
        trusted = self._speaks_mavlink(data)
        if trusted is None:
            return None  # garbage does not take anybody's slot
        victim = eviction_victim(self.peers.values(), trusted, self.signing.enabled)
        if victim is None:
            return None
        now = time.monotonic()
        self._drop_peer(victim)
        self.counters.peer_evicted += 1
        if self.echo is not None and now - self._last_eviction_note >= EVICTION_NOTE_S:
            self._last_eviction_note = now
            self.echo(
                mav.SEV_INFO,
                f"Link: {MAX_PEERS} peers, {addr[0]}:{addr[1]} took the slot of "
                f"{victim.addr[0]}:{victim.addr[1]} (silent {now - victim.last_heard:.1f} s; "
                f"{self.counters.peer_evicted} replaced so far)",
            )
        return self._add_peer(addr)

    def _speaks_mavlink(self, data: bytes) -> bool | None:
        """None unless ``data`` holds a valid frame; else whether one is correctly signed."""
        try:
            msgs = mav.new_rx().parse_buffer(data) or ()
        except Exception:
            return None
        valid = trusted = False
        for m in msgs:
            if m.get_msgId() == M.MAVLINK_MSG_ID_BAD_DATA or isinstance(m, M.MAVLink_unknown):
                continue
            valid = True
            if self.signing.enabled and self.signing.authentic(m.get_msgbuf(), _is_signed(m)):
                trusted = True
        return trusted if valid else None

    # -- output helpers --------------------------------------------------------------

    def broadcast(self, msg: Any) -> None:
        """Send ``msg`` to every peer."""
        for peer in self.peers.values():
            if peer.valid:
                peer.send(msg)

    def _next_text_id(self) -> int:
        self._text_id = self._text_id % 255 + 1
        return self._text_id

    def statustext(self, text: str, severity: int = mav.SEV_WARNING, peer: Peer | None = None):
        """Send a STATUSTEXT to ``peer``, or to every peer when None."""
        msgs = telemetry.statustext(severity, text, self._next_text_id())
        for msg in msgs:
            if peer is None:
                self.broadcast(msg)
            else:
                peer.send(msg)
        if self.echo is not None:
            self.echo(severity, text)

    def _vehicle_message(self, severity: int, text: str) -> None:
        self.statustext(text, severity)

    # -- input -----------------------------------------------------------------------

    def poll(self, limit: int = MAX_DATAGRAMS) -> int:
        """Read and handle up to ``limit`` pending datagrams; returns how many were read."""
        n = 0
        sock = self.sock
        while n < limit:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # e.g. an ICMP error reported for an earlier send; nothing to read.
                self.counters.send_errors += 1
                continue
            n += 1
            self.counters.datagrams += 1
            addr = addr[:2]
            peer = self.peers.get(addr)
            if peer is None:
                peer = self._admit(addr, data)
                if peer is None:
                    self.counters.peer_refused += 1
                    continue
            self._datagram(peer, data)
        return n

    def _datagram(self, peer: Peer, data: bytes) -> None:
        rx = peer.rx
        try:
            msgs = rx.parse_buffer(data) or ()
        except Exception:
            msgs = ()
            self.counters.bad_frames += 1
        for m in msgs:
            self._message(peer, m)
        if rx.buf_len():
            # A datagram carries whole frames: what is left is a truncated frame, not
            # the start of one continued in the next datagram.
            self.counters.bad_frames += 1
        rx.buf = bytearray()
        rx.buf_index = 0
        rx.expected_length = M.HEADER_LEN_V1 + 2

    def _message(self, peer: Peer, m: Any) -> None:
        mid = m.get_msgId()
        if mid == M.MAVLINK_MSG_ID_BAD_DATA:
            self.counters.bad_frames += 1
            return
        if isinstance(m, M.MAVLink_unknown):
            self.counters.unknown_ids += 1
            return
        self.counters.packets += 1
        signed_ok = True
        if self.signing.enabled:
            hdr = m.get_header()
            result = self.signing.check(
                m.get_msgbuf(), hdr.srcSystem, hdr.srcComponent, _is_signed(m)
            )
            signed_ok = result == "ok"
            if not signed_ok and mid not in UNSIGNED_OK:
                self.counters.sig_rejected += 1
                return
            peer.trusted |= signed_ok
        peer.signed_ok = signed_ok
        peer.last_heard = time.monotonic()
        peer.sysid, peer.compid = m.get_srcSystem(), m.get_srcComponent()
        if not peer.valid:
            self._greet(peer)
        handler = self._dispatch.get(mid)
        if handler is None:
            return
        try:
            handler(peer, m)
        except Exception:
            # Whatever a message contains, it must not stop the vehicle.
            self.counters.handler_errors += 1

    def _heartbeat(self, peer: Peer, m: Any) -> None:
        # Only the vehicle's ground station (SYSID_MYGCS, as ArduPilot) feeds the
        # failsafe; with signing on, only its signed heartbeats.
        if m.type == M.MAV_TYPE_GCS and peer.signed_ok and self.commands.from_my_gcs(m):
            self.vehicle.gcs_heartbeat(peer.addr)
        if m.type == M.MAV_TYPE_GCS:
            # Passed on to the other peers as it came, as ArduPilot routes a broadcast
            # message to its other links: a ground station hears that another one is there.
            buf = m.get_msgbuf()
            for other in self.peers.values():
                if other is not peer and other.valid:
                    other.send_bytes(buf)

    def _request_data_stream(self, peer: Peer, m: Any) -> None:
        if not mav.targets_us(m.target_system, m.target_component):
            self.counters.wrong_target += 1
            return
        if not peer.streams.set_group(
            m.req_stream_id, float(m.req_message_rate), bool(m.start_stop), self.vehicle.time_us
        ):
            self.counters.bad_values += 1

    def _setup_signing(self, peer: Peer, m: Any) -> None:
        if not mav.targets_us(m.target_system, m.target_component):
            self.counters.wrong_target += 1
            return
        key = bytes(bytearray(m.secret_key))
        if len(key) != 32 or not 0 <= m.initial_timestamp <= TIMESTAMP_MAX:
            self.counters.bad_values += 1
            return
        self.signing.set_key(key, m.initial_timestamp)
        for p in self.peers.values():
            self.signing.configure_tx(p.tx, p.tx.signing.link_id)
        self.statustext(
            "Signing key set" if self.signing.enabled else "Signing disabled", mav.SEV_NOTICE
        )

    # -- output ----------------------------------------------------------------------

    def _service_bulk(self) -> None:
        now = time.monotonic()
        dt = now - self._last_bulk
        self._last_bulk = now
        for peer in self.peers.values():
            peer.tokens = min(BULK_BURST, peer.tokens + dt * self.bulk_rate)
            if not peer.busy:
                continue
            budget = int(peer.tokens)
            if budget <= 0:
                continue
            try:
                used = self.params.service(peer, budget)
                used += self.logs.service(peer, budget - used)
                used += self.ftp.service(peer, budget - used)
            except Exception:
                self.counters.handler_errors += 1
                peer.param_queue.clear()
                peer.ftp_bursts.clear()
                self.logs.stop(peer)
                used = budget
            peer.tokens -= used

    def _flush(self) -> None:
        for peer in self.peers.values():
            peer.flush()

    def _housekeeping(self) -> None:
        now = time.monotonic()
        if now - self._last_house < 1.0:
            return
        self._last_house = now
        self._expire_peers(now)
        if self.signing.save_error is not None and not self._told_save_error:
            self._told_save_error = True
            self.statustext(self.signing.save_error, mav.SEV_WARNING)
        if self.signing.enabled:
            self.signing.tick()
            for peer in self.peers.values():
                sig = peer.tx.signing
                sig.timestamp = max(sig.timestamp, self.signing.timestamp)

    def _busy(self) -> bool:
        return any(p.busy for p in self.peers.values())

    def _wait_until(self, deadline: float) -> None:
        """Serve input and bulk data until the wall clock reaches ``deadline``."""
        while self.running:
            now = time.monotonic()
            left = deadline - now
            if left <= 0:
                return
            if self._busy():
                left = min(left, 0.001)
            try:
                ready, _, _ = select.select([self.sock], [], [], left)
            except (InterruptedError, ValueError):
                ready = []
            if ready:
                self.poll()
            self._service_bulk()
            self._flush()

    def step(self) -> None:
        """One iteration: input, one control period, telemetry, bulk data."""
        self.commands.apply_held(self.peers.values())
        self.poll()
        v = self.vehicle
        v.step()
        telemetry.send_due(self.builder, (p for p in self.peers.values() if p.valid), v.time_us)
        self._service_bulk()
        self._housekeeping()
        self._flush()

    def run(self, duration_s: float | None = None) -> None:
        """Run until :meth:`stop` (or for ``duration_s`` of simulation time)."""
        self.running = True
        v = self.vehicle
        t_wall = time.monotonic()
        t_sim = v.time_s
        end = None if duration_s is None else v.time_s + duration_s
        max_lag = MAX_LAG_S
        if self.speedup is not None:
            # Catching up after a stall runs steps back to back, faster than the ground
            # station can answer; give up the lost time after a couple of periods instead.
            max_lag = max(min(MAX_LAG_S, MAX_LAG_STEPS / v.control_hz / self.speedup), 5e-4)
        try:
            while self.running and (end is None or v.time_s < end):
                self.step()
                if self.speedup is None:
                    continue
                target = t_wall + (v.time_s - t_sim) / self.speedup
                now = time.monotonic()
                if now < target:
                    self._wait_until(target)
                elif now - target > max_lag:
                    # Too slow to keep up: carry on from here rather than rushing.
                    t_wall += now - target
        finally:
            self.running = False
            self._flush()

    def stop(self) -> None:
        """Ask :meth:`run` to return after the current iteration (signal-safe)."""
        self.running = False

    def close(self) -> None:
        """Close transfers and the socket; keep the signing clock for the next start."""
        for peer in self.peers.values():
            self.logs.stop(peer)
        try:
            self.signing.close()
        except OSError:
            pass
        self.sock.close()


def _is_signed(m: Any) -> bool:
    """Whether a frame's header says it carries a signature."""
    return bool(getattr(m.get_header(), "incompat_flags", 0) & M.MAVLINK_IFLAG_SIGNED)


def echo_stderr(severity: int, text: str) -> None:
    """Print a STATUSTEXT on stderr."""
    print(f"[{telemetry.sev_name(severity)}] {text}", file=sys.stderr, flush=True)


def parse_hostport(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``HOST:PORT`` (or ``:PORT`` / ``PORT``) as a socket address."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "", text
    port_n = int(port)
    if not 0 <= port_n <= 65535:
        raise ValueError(f"bad port in {text!r}")
    return (host or default_host, port_n)
