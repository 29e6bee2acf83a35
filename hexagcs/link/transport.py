"""Non-blocking byte transports on the asyncio event loop: UDP in, UDP out and TCP.

TCP delivers received bytes to a callback ``on_data(data, False)``: a stream, whose frames
may be split across reads. UDP drains its socket on every wake-up and delivers the
datagrams read to ``on_datagrams(datagrams)``, each holding whole frames: more than one
says the ground station fell behind, which the connection uses to skip stale telemetry.
"""

from __future__ import annotations

import abc
import asyncio
import errno
import socket
import time
from collections.abc import Callable

from hexagcs.errors import NoVehicleError
from hexagcs.link.address import Address

#: Kernel buffers large enough for a burst of bulk packets while the loop is busy.
SOCK_BUF = 4 << 20

OnData = Callable[[bytes, bool], None]
OnDatagrams = Callable[[list[bytes]], None]
#: Datagrams read per wake-up at most, so that a flood cannot starve the event loop.
MAX_BATCH = 512
RECV_SIZE = 65536


def _big_buffers(sock: socket.socket) -> None:
    for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, SOCK_BUF)
        except OSError:
            pass  # the default works, only with more loss under load


class Transport(abc.ABC):
    """Interface of every transport."""

    description = ""

    @abc.abstractmethod
    def send(self, data: bytes) -> None:
        """Queue ``data`` for sending (never blocks; dropped when there is no peer yet)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Close the socket."""


#: Wall seconds a ``udpin`` port in use is tried again: asyncio closes a connection's
#: socket only on its loop's next turn, so a connection opened right after another on the
#: same port (a campaign after a parameter upload) finds it still bound for a moment.
BIND_RETRY_S = 1.0


async def _bind_when_free(sock: socket.socket, target: tuple) -> None:
    end = time.monotonic() + BIND_RETRY_S
    while True:
        try:
            sock.bind(target)
            return
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE or time.monotonic() >= end:
                raise
        await asyncio.sleep(0.02)


class UdpTransport(Transport):
    """UDP: ``udpout`` sends to a fixed address, ``udpin`` answers the last sender.

    The socket is read directly from the event loop (not through asyncio's datagram
    transport, which hands over one datagram per loop turn): each wake-up reads all that
    is queued, up to :data:`MAX_BATCH`, and delivers it at once.
    """

    def __init__(self, on_datagrams: OnDatagrams) -> None:
        self.on_datagrams = on_datagrams
        self.peer: tuple | None = None
        self.udpin = False
        self.send_errors = 0  # ICMP errors of earlier sends, full send buffers
        self._sock: socket.socket | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    async def open(self, address: Address) -> None:
        loop = asyncio.get_running_loop()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        _big_buffers(sock)
        try:
            target = (socket.gethostbyname(address.host), address.port)
            if address.scheme == "udpin":
                await _bind_when_free(sock, target)
                self.udpin = True
            else:
                await _bind_when_free(sock, ("0.0.0.0", address.local_port))
                self.peer = target
            sock.setblocking(False)
        except OSError as exc:
            sock.close()
            verb = "listen on" if address.scheme == "udpin" else "send to"
            raise NoVehicleError(f"cannot {verb} {address}: {exc.strerror or exc}") from exc
        self.description = str(address)
        self._sock, self._loop = sock, loop
        loop.add_reader(sock.fileno(), self._read_ready)

    def _read_ready(self) -> None:
        sock = self._sock
        if sock is None:
            return
        batch: list[bytes] = []
        for _ in range(MAX_BATCH):
            try:
                data, addr = sock.recvfrom(RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ICMP port unreachable for an earlier send (no vehicle there yet): the
                # next heartbeat tries again, the connect timeout decides.
                self.send_errors += 1
                continue
            if self.udpin:
                self.peer = addr  # answer whoever spoke last; udpout keeps its target
            batch.append(data)
        if batch:
            self.on_datagrams(batch)

    def send(self, data: bytes) -> None:
        if self._sock is None or self.peer is None:
            return
        try:
            self._sock.sendto(data, self.peer)
        except OSError:
            # A full send buffer or an ICMP error: lost like a dropped packet.
            self.send_errors += 1

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is None:
            return
        if self._loop is not None and not self._loop.is_closed():
            self._loop.remove_reader(sock.fileno())
        sock.close()


class _TcpProtocol(asyncio.Protocol):
    def __init__(self, owner: TcpTransport) -> None:
        self.owner = owner

    def data_received(self, data: bytes) -> None:
        self.owner.on_data(data, False)

    def connection_lost(self, exc: Exception | None) -> None:
        self.owner.closed = True


class TcpTransport(Transport):
    """TCP client."""

    def __init__(self, on_data: OnData) -> None:
        self.on_data = on_data
        self.closed = False
        self._transport: asyncio.Transport | None = None

    async def open(self, address: Address, timeout: float) -> None:
        loop = asyncio.get_running_loop()
        try:
            self._transport, _ = await asyncio.wait_for(
                loop.create_connection(lambda: _TcpProtocol(self), address.host, address.port),
                timeout,
            )
        except (OSError, TimeoutError) as exc:
            why = getattr(exc, "strerror", None) or str(exc) or "timed out"
            raise NoVehicleError(f"cannot connect to {address}: {why}") from exc
        sock = self._transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.description = str(address)

    def send(self, data: bytes) -> None:
        if self._transport is not None and not self._transport.is_closing():
            self._transport.write(data)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


async def open_transport(
    address: Address, on_data: OnData, on_datagrams: OnDatagrams, timeout: float = 10.0
) -> Transport:
    """Open the transport for ``address``: TCP delivers to ``on_data``, UDP to
    ``on_datagrams``.

    Raises
    ------
    NoVehicleError
        When the socket cannot be opened or the TCP connection is refused.
    """
    if address.scheme == "tcp":
        tcp = TcpTransport(on_data)
        await tcp.open(address, timeout)
        return tcp
    udp = UdpTransport(on_datagrams)
    await udp.open(address)
    return udp
