"""Reading a log back: through pymavlink (:func:`read_log`, :func:`read_units`), the
reference every ArduPilot tool shares, and with numpy (:func:`read_log_fast`) for long logs.

The vehicle itself reads no logs: these check what the writer wrote. The ground station's
reader of any vehicle's logs is :mod:`hexagcs.logfiles`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from sitl.dataflash.formats import FORMATS


def _open_reader(path: str | os.PathLike):
    from pymavlink import DFReader

    if os.path.getsize(path) == 0:
        return None  # pymavlink cannot map an empty file
    return DFReader.DFReader_binary(os.fspath(path), zero_time_base=True)


def read_log(path: str | os.PathLike) -> dict[str, dict[str, np.ndarray]]:
    """Read a ``.bin`` log with pymavlink's ``DFReader_binary``.

    Parameters
    ----------
    path : str or os.PathLike
        The log file.

    Returns
    -------
    dict
        Message name -> label -> array of that field over the records, in file order,
        with the format scales applied (``c`` fields in units, not hundredths). Text
        fields are arrays of ``str``; ``a`` fields are ``(n, 32)`` int arrays. FMT,
        FMTU, UNIT and MULT records are included like any other.
    """
    reader = _open_reader(path)
    if reader is None:
        return {}
    lists: dict[str, dict[str, list]] = {}
    try:
        while True:
            m = reader.recv_msg()
            if m is None:
                break
            name = m.get_type()
            cols = lists.get(name)
            if cols is None:
                cols = lists[name] = {label: [] for label in m.fmt.columns}
            for label, values in cols.items():
                v = getattr(m, label)
                values.append(list(v) if m.fmt.format[m.fmt.colhash[label]] == "a" else v)
    finally:
        _close_reader(reader)
    return {name: {k: np.asarray(v) for k, v in cols.items()} for name, cols in lists.items()}


def read_units(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """Unit of every field as pymavlink resolves it from FMTU, UNIT and MULT.

    Returns
    -------
    dict
        Message name -> label -> unit string (e.g. ``"rad/s"``, ``"us"``; ``""`` for none).
    """
    reader = _open_reader(path)
    if reader is None:
        return {}
    try:
        return {
            fmt.name: {label: fmt.get_unit(label) for label in fmt.columns}
            for fmt in reader.formats.values()
        }
    finally:
        _close_reader(reader)


def _close_reader(reader: Any) -> None:
    # Release the file and its memory map now rather than at garbage collection, so the
    # file can be deleted or rewritten straight after (and on every platform).
    try:
        reader.data_map.close()
    except Exception:
        pass
    try:
        reader.filehandle.close()
    except Exception:
        pass


def read_log_fast(
    path: str | os.PathLike, names: Iterable[str] | None = None
) -> dict[str, dict[str, np.ndarray]]:
    """Read numeric messages of a ``.bin`` log with numpy; same result as :func:`read_log`.

    Walks the record headers once, then decodes each message type in one go with a
    structured dtype (pymavlink decodes record by record, which is minutes for a long
    campaign's log). Text fields are decoded to ``str`` too; a record cut off at the end
    of the file is ignored, and so is anything after bytes that are not a record header.

    Parameters
    ----------
    names : iterable of str, optional
        Only these message types (FMT is always read).
    """
    data = np.fromfile(os.fspath(path), dtype=np.uint8)
    buf = data.tobytes()
    n = len(buf)
    want = set(names) if names is not None else None
    fmts: dict[int, tuple[str, int, str, list[str]]] = {128: ("FMT", 89, "BBnNZ", [])}
    offsets: dict[int, list[int]] = {}
    i = 0
    while i + 3 <= n:
        if buf[i] != 0xA3 or buf[i + 1] != 0x95:
            break  # not a record: stop, as the readers do at garbage
        mid = buf[i + 2]
        f = fmts.get(mid)
        if f is None:
            break
        length = f[1]
        if i + length > n:
            break  # truncated last record
        if mid == 128:
            typ, ln = buf[i + 3], buf[i + 4]
            name = buf[i + 5 : i + 9].rstrip(b"\0").decode("ascii", "replace")
            fmt = buf[i + 9 : i + 25].rstrip(b"\0").decode("ascii", "replace")
            labels = buf[i + 25 : i + 89].rstrip(b"\0").decode("ascii", "replace").split(",")
            fmts[typ] = (name, ln, fmt, labels)
        else:
            offsets.setdefault(mid, []).append(i)
        i += length
    out: dict[str, dict[str, np.ndarray]] = {}
    for mid, offs in offsets.items():
        name, length, fmt, labels = fmts[mid]
        if want is not None and name not in want:
            continue
        fields = [("_hdr", "V3")] + [(lb, FORMATS[c][1]) for lb, c in zip(labels, fmt, strict=True)]
        dt = np.dtype(fields)
        if dt.itemsize != length:
            continue  # a format this reader does not know the size of
        idx = np.asarray(offs)[:, None] + np.arange(length)[None, :]
        rec = data[idx].reshape(-1).view(dt)
        cols: dict[str, np.ndarray] = {}
        for lb, c in zip(labels, fmt, strict=True):
            col = rec[lb]
            kind = FORMATS[c][3]
            scale = FORMATS[c][2]
            if kind == "str":
                col = np.array([v.rstrip(b"\0").decode("ascii", "replace") for v in col])
            elif scale is not None:
                col = col.astype(float) / scale
            elif c == "M":
                col = col.astype(np.int64)
            cols[lb] = col
        out[name] = cols
    return out
