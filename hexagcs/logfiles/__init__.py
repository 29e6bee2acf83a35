"""Flight logs of other autopilots: ArduPilot DataFlash and PX4 ULog.

* :func:`load` reads either kind (by content, not by name) into a
  :class:`~hexagcs.logfiles.flightlog.FlightLog`: topics as time series with units,
  parameters, modes, armed and airborne intervals, provenance.
* :func:`read_params` gives only the parameters the vehicle flew with and who it was.
* :mod:`hexagcs.logfiles.dataflash` is the one ground-side DataFlash reader
  (``read``, ``load``, ``read_messages``), :mod:`hexagcs.logfiles.ulog` reads ULog through
  pyulog.

See docs/logfiles.md.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from hexagcs.logfiles.flightlog import FlightLog, LogError, ModeChange, Provenance, Topic

__all__ = ["FlightLog", "LogError", "LogParams", "ModeChange", "Provenance", "Topic",
           "kind_of", "load", "read_params"]  # fmt: skip

ULOG_MAGIC = b"ULog\x01\x12\x35"


#: The reader module of each kind of log (imported when a log of that kind is read).
READERS = {"dataflash": "hexagcs.logfiles.dataflash", "ulog": "hexagcs.logfiles.ulog"}


def kind_of(path: str | os.PathLike) -> str:
    """``"ulog"`` or ``"dataflash"`` from the file's first bytes; LogError otherwise."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            head = fh.read(8)
    except FileNotFoundError:
        raise LogError(f"no such file: {p}") from None
    except OSError as exc:
        raise LogError(f"cannot read {p}: {exc.strerror or exc}") from None
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head[:2] == b"\xa3\x95":
        return "dataflash"
    raise LogError(f"{p}: neither an ArduPilot DataFlash log nor a PX4 ULog")


def load(path: str | os.PathLike, types: Iterable[str] | None = None) -> FlightLog:
    """Read a DataFlash or ULog file; ``types`` limits the messages/topics decoded."""
    reader = importlib.import_module(READERS[kind_of(path)])
    return reader.load(path, types)


@dataclass(frozen=True)
class LogParams:
    """The parameters a vehicle flew with, and which autopilot it was."""

    params: dict[str, float]
    provenance: Provenance
    kind: str


def read_params(path: str | os.PathLike) -> LogParams:
    """The vehicle's parameters (last logged values) and its autopilot/version/frame.

    For the gains the vehicle flew in the log: ArduPilot ``ATC_RAT_*``, PX4
    ``MC_ROLLRATE_*``… Only the small messages are decoded.
    """
    log = load(path, types=())
    return LogParams(dict(log.params), log.provenance, log.kind)
