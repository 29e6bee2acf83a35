"""Vehicle addresses in pymavlink's notation.

``udpin:HOST:PORT`` listens (the vehicle sends to us; we answer whoever spoke last),
``udpout:HOST:PORT`` sends to a vehicle that listens (``hexa-sitl --listen``),
``tcp:HOST:PORT`` connects to a TCP server. ``udp:`` is ``udpin:`` as in mavutil.

``udpout:HOST:PORT:LOCALPORT`` sends from our UDP port ``LOCALPORT`` instead of one the
system picks. A vehicle that answers only the first ground station it heard on a link
(PX4: the sender of the first packet is that link's partner until it restarts) answers
every later session that uses the same ``LOCALPORT``.
"""

from __future__ import annotations

from typing import NamedTuple

from hexagcs.errors import UsageError

SCHEMES = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcp": "tcp"}


class Address(NamedTuple):
    """A parsed vehicle address."""

    scheme: str  # "udpin", "udpout" or "tcp"
    host: str
    port: int
    local_port: int = 0  # udpout: our own port (0: the system picks one)

    def __str__(self) -> str:
        local = f":{self.local_port}" if self.local_port else ""
        return f"{self.scheme}:{self.host}:{self.port}{local}"


def _port(text: str, what: str, address: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise UsageError(f"bad address {address!r}: {what} {text!r} is not a number") from None
    if not 0 < n <= 65535:
        raise UsageError(f"bad address {address!r}: {what} out of range")
    return n


def parse_address(text: str) -> Address:
    """Parse ``SCHEME:HOST:PORT``.

    Raises
    ------
    UsageError
        For an unknown scheme or a missing or bad port.
    """
    scheme, sep, rest = text.strip().partition(":")
    if not sep or scheme.lower() not in SCHEMES:
        raise UsageError(
            f"bad address {text!r}: expected udpin:HOST:PORT, udpout:HOST:PORT[:LOCALPORT] "
            "or tcp:HOST:PORT"
        )
    kind = SCHEMES[scheme.lower()]
    local = 0
    fields = rest.split(":")
    if kind == "udpout" and len(fields) == 3:
        local = _port(fields[2], "local port", text)
        rest = ":".join(fields[:2])
    host, sep, port = rest.rpartition(":")
    if not sep:
        raise UsageError(f"bad address {text!r}: no port")
    port_n = _port(port, "port", text)
    if not host:
        host = "0.0.0.0" if kind == "udpin" else "127.0.0.1"
    return Address(kind, host, port_n, local)
