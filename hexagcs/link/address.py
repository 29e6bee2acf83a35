"""Vehicle addresses in pymavlink's notation.

``udpin:HOST:PORT`` listens (the vehicle sends to us; we answer whoever spoke last),
``udpout:HOST:PORT`` sends to a vehicle that listens (``hexa-sitl --listen``),
``tcp:HOST:PORT`` connects to a TCP server. ``udp:`` is ``udpin:`` as in mavutil.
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

    def __str__(self) -> str:
        return f"{self.scheme}:{self.host}:{self.port}"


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
            f"bad address {text!r}: expected udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT"
        )
    host, sep, port = rest.rpartition(":")
    if not sep:
        raise UsageError(f"bad address {text!r}: no port")
    try:
        port_n = int(port)
    except ValueError:
        raise UsageError(f"bad address {text!r}: port {port!r} is not a number") from None
    if not 0 < port_n <= 65535:
        raise UsageError(f"bad address {text!r}: port out of range")
    kind = SCHEMES[scheme.lower()]
    if not host:
        host = "0.0.0.0" if kind == "udpin" else "127.0.0.1"
    return Address(kind, host, port_n)
