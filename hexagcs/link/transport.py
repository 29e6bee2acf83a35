"""Non-blocking byte transports on the asyncio event loop: UDP in, UDP out and TCP.

A transport delivers received bytes to a callback ``on_data(data, datagram)`` where
``datagram`` is True when ``data`` holds whole frames (UDP) and False for a stream (TCP),
whose frames may be split across reads.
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


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, owner: UdpTransport) -> None:
        self.owner = owner

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        self.owner.peer = addr
        self.owner.on_data(data, True)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable for an earlier send (no vehicle there yet): the next
        # heartbeat tries again, the connect timeout decides.
        self.owner.send_errors += 1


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
    """UDP: ``udpout`` sends to a fixed address, ``udpin`` answers the last sender."""

    def __init__(self, on_data: OnData) -> None:
        self.on_data = on_data
        self.peer: tuple | None = None
        self.send_errors = 0
        self._transport: asyncio.DatagramTransport | None = None

    async def open(self, address: Address) -> None:
        loop = asyncio.get_running_loop()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        _big_buffers(sock)
        try:
            target = (socket.gethostbyname(address.host), address.port)
            if address.scheme == "udpin":
                await _bind_when_free(sock, target)
            else:
                await _bind_when_free(sock, ("0.0.0.0", address.local_port))
                self.peer = target
            sock.setblocking(False)
        except OSError as exc:
            sock.close()
            verb = "listen on" if address.scheme == "udpin" else "send to"
            raise NoVehicleError(f"cannot {verb} {address}: {exc.strerror or exc}") from exc
        self.description = str(address)
        self._transport, _ = await loop.create_datagram_endpoint(
            lambda: _UdpProtocol(self), sock=sock
        )

    def send(self, data: bytes) -> None:
        if self._transport is None or self.peer is None or self._transport.is_closing():
            return
        self._transport.sendto(data, self.peer)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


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


async def open_transport(address: Address, on_data: OnData, timeout: float = 10.0) -> Transport:
    """Open the transport for ``address``, delivering received bytes to ``on_data``.

    Raises
    ------
    NoVehicleError
        When the socket cannot be opened or the TCP connection is refused.
    """
    if address.scheme == "tcp":
        tcp = TcpTransport(on_data)
        await tcp.open(address, timeout)
        return tcp
    udp = UdpTransport(on_data)
    await udp.open(address)
    return udp
