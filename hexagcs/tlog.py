"""Telemetry logs (``.tlog``): every packet of a session, as MAVProxy writes them.

Each packet sent or received is written as an 8-byte big-endian timestamp (µs since
the Unix epoch) followed by the MAVLink frame, exactly as it was on the wire; pymavlink
reads such files with ``mavutil.mavlink_connection("session.tlog")`` and so do
``mavlogdump.py`` and MAVExplorer. The default place is ``./hexagcs-logs/``, next to the
downloaded onboard logs.
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Iterable
from pathlib import Path

from hexagcs.errors import FileFormatError

DEFAULT_DIR = Path("hexagcs-logs")

_STAMP = struct.Struct(">Q")


def default_path(directory: str | os.PathLike | None = None) -> Path:
    """A new file name for this session: ``DIR/YYYYmmdd-HHMMSS-PID.tlog``."""
    d = Path(directory) if directory is not None else DEFAULT_DIR
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return d / f"{stamp}-{os.getpid()}.tlog"


class TlogWriter:
    """Appends packets to a ``.tlog`` file.

    Parameters
    ----------
    path : str or os.PathLike
        The file; its directory is created. An existing file is appended to.

    Raises
    ------
    FileFormatError
        When the file cannot be opened.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # Buffered: a bulk download writes tens of thousands of packets a second.
            self._fh = open(self.path, "ab", buffering=1 << 18)
        except OSError as exc:
            raise FileFormatError(f"{self.path}: cannot write tlog: {exc.strerror or exc}") from exc
        self.packets = 0

    def write(self, frame: bytes, t_us: int | None = None) -> None:
        """Write one frame stamped ``t_us`` (now when None)."""
        if self._fh.closed:
            return
        stamp = _STAMP.pack(int(time.time() * 1e6) if t_us is None else t_us)
        self._fh.write(stamp + frame)
        self.packets += 1

    def write_frames(self, frames: Iterable[bytes], t_us: int | None = None) -> None:
        """Write several frames received together with one timestamp."""
        if self._fh.closed:
            return
        stamp = _STAMP.pack(int(time.time() * 1e6) if t_us is None else t_us)
        parts = []
        for f in frames:
            parts.append(stamp)
            parts.append(f)
        self.packets += len(parts) // 2
        self._fh.write(b"".join(parts))

    def flush(self) -> None:
        if not self._fh.closed:
            self._fh.flush()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if not self._fh.closed:
            try:
                self._fh.close()
            except OSError:
                pass
