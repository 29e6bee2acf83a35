"""MAVLink frames found in raw bytes, and the checksum, without building messages.

pymavlink's parser builds a Python object for every frame (about 14 µs for a LOG_DATA),
too slow for bulk downloads at tens of thousands of packets per second. The link
therefore cuts datagrams into frames here, checks the CRC of the bulk ones itself and
reads their few fields with :mod:`struct`; every other frame goes to pymavlink whole.
"""

from __future__ import annotations

import binascii
from collections.abc import Callable
from typing import NamedTuple

from hexagcs.link.mav import M

V1 = 0xFE
V2 = 0xFD
SIGNED = M.MAVLINK_IFLAG_SIGNED
SIG_LEN = M.MAVLINK_SIGNATURE_BLOCK_LEN  # 13


def _mcrf4xx_fallback(data: bytes, crc: int = 0xFFFF) -> int:
    # CRC-16/MCRF4XX is the bit-reflected form of CRC-CCITT (poly 0x1021) that
    # binascii.crc_hqx computes in C: reflect every input byte and the result.
    return _rev16(binascii.crc_hqx(bytes(data).translate(_REV8), _rev16(crc)))


_REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def _rev16(x: int) -> int:
    return (_REV8[x & 0xFF] << 8) | _REV8[x >> 8]


try:  # the C implementation pymavlink itself uses when it is installed
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - depends on the environment
    _mcrf4xx = None

mcrf4xx: Callable[[bytes, int], int] = _mcrf4xx or _mcrf4xx_fallback


class Frame(NamedTuple):
    """Where one complete frame lies in a buffer."""

    start: int
    end: int
    msgid: int
    seq: int
    sysid: int
    compid: int


def split(buf: bytes | bytearray) -> tuple[list[Frame], int, int]:
    """Cut ``buf`` into complete frames.

    Returns
    -------
    frames : list of Frame
        The complete frames, in order.
    used : int
        Bytes consumed (frames and junk); ``buf[used:]`` starts an incomplete frame.
    junk : int
        Bytes skipped because they did not start a frame.
    """
    frames: list[Frame] = []
    n = len(buf)
    i = 0
    junk = 0
    while i < n:
        magic = buf[i]
        if magic == V2:
            if i + 10 > n:
                break
            length = 12 + buf[i + 1] + (SIG_LEN if buf[i + 2] & SIGNED else 0)
            if i + length > n:
                break
            msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
            frames.append(Frame(i, i + length, msgid, buf[i + 4], buf[i + 5], buf[i + 6]))
            i += length
        elif magic == V1:
            if i + 6 > n:
                break
            length = 8 + buf[i + 1]
            if i + length > n:
                break
            frames.append(Frame(i, i + length, buf[i + 5], buf[i + 2], buf[i + 3], buf[i + 4]))
            i += length
        else:
            j = i + 1
            while j < n and buf[j] != V2 and buf[j] != V1:
                j += 1
            junk += j - i
            i = j
    return frames, i, junk


def crc_ok(buf: bytes | bytearray, f: Frame) -> bool:
    """Whether frame ``f`` of ``buf`` (MAVLink 1 or 2) has a good checksum."""
    info = M.mavlink_map.get(f.msgid)
    if info is None:
        return False
    head = 10 if buf[f.start] == V2 else 6
    crc_end = f.start + head + buf[f.start + 1]
    crc = mcrf4xx(bytes([info.crc_extra]), mcrf4xx(bytes(buf[f.start + 1 : crc_end]), 0xFFFF))
    return crc == buf[crc_end] | (buf[crc_end + 1] << 8)


def payload_v2(buf: bytes | bytearray, f: Frame, size: int) -> bytes | None:
    """The payload of MAVLink 2 frame ``f`` zero-padded to ``size``; None if CRC is bad.

    MAVLink 2 drops trailing zero bytes of a payload on the wire; they are put back.
    """
    if buf[f.start] != V2 or not crc_ok(buf, f):
        return None
    plen = buf[f.start + 1]
    payload = bytes(buf[f.start + 10 : f.start + 10 + plen])
    if plen < size:
        payload += bytes(size - plen)
    return payload
