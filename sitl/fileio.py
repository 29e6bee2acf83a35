"""Atomic file writes: readers see the old file or the new one, never a part.

Used by the vehicle (parameters, signing key, LASTLOG.TXT) and, as a small public utility,
by the ground station for everything it writes.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def atomic_write_text(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` so that readers see either the old or the new file."""
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically (temporary file, fsync, rename).

    The temporary file (``.NAME.XXXX`` next to ``path``) is removed whatever fails;
    only a process killed mid-write leaves one, which
    :func:`remove_stale_temporaries` clears at the next start.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path), dir=path.parent)
    try:
        try:
            fh = os.fdopen(fd, "wb")
        except BaseException:
            os.close(fd)
            raise
        with fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _temp_prefix(path: Path) -> str:
    return f".{path.name}."


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Delete the temporaries :func:`atomic_write_bytes` left next to ``path``.

    Call at start, before anything writes ``path``: a temporary is only left behind by
    a process killed between creating it and renaming it over ``path``. Returns the
    files removed.
    """
    path = Path(path)
    removed = []
    try:
        candidates = list(path.parent.glob(_temp_prefix(path) + "*"))
    except OSError:
        return removed
    for tmp in candidates:
        try:
            if tmp.is_file():
                tmp.unlink()
                removed.append(tmp)
        except OSError:
            pass
    return removed
