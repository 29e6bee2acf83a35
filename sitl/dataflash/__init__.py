"""Onboard log in ArduPilot's DataFlash ``.bin`` format.

A log is a plain sequence of records, each ``0xA3 0x95 <message id>`` followed by the
message's fields packed little-endian without padding. The log describes itself: an FMT
record gives each message's id, length, name, field format characters and labels before
the first record of that message; FMTU records give each field's unit and multiplier ids,
resolved through the UNIT and MULT tables written at the start. PARM, MSG and MODE carry
parameters, text messages and flight-mode changes. Anything that reads ArduPilot logs
(pymavlink's ``DFReader``, ``mavlogdump.py``, MAVExplorer, Mission Planner) reads these.

:class:`DataFlashWriter` writes one log, record by record (:meth:`~DataFlashWriter.write`)
or a block of records at once from numpy columns (:meth:`~DataFlashWriter.write_many`),
buffering in memory and handing whole records to the operating system on
:meth:`~DataFlashWriter.flush`, so a crash of the process loses only what was not yet
flushed and never leaves a half-described log. :class:`LogStore` keeps a directory of
numbered logs like ArduPilot's ``logs/`` (``00000001.BIN``..., ``LASTLOG.TXT``).
:func:`read_log` reads a log back through pymavlink, for tests and tools.

Modules: :mod:`~sitl.dataflash.formats` (header, ids, format characters, units),
:mod:`~sitl.dataflash.records` (one message's layout and value conversion),
:mod:`~sitl.dataflash.writer`, :mod:`~sitl.dataflash.store` (the log directory and the
``LOG_*`` parameters) and :mod:`~sitl.dataflash.readers`.

Values are given to the writer in physical units: a field with a scaled format character
(``c``/``C``/``e``/``E`` hundredths, ``L`` 1e-7 degrees) takes the physical value and the
writer stores the rounded scaled integer, which is what readers divide back out.
"""

from sitl.dataflash.formats import (
    BUILTIN_IDS,
    FMT_ID,
    FMT_LENGTH,
    FORMAT_CHARS,
    HEAD1,
    HEAD2,
    MULTS,
    UNITS,
    Field,
)
from sitl.dataflash.readers import read_log, read_log_fast, read_units
from sitl.dataflash.store import LASTLOG, LOG_NAME_RE, MAX_LOG_ID, PARAMS, LogStore
from sitl.dataflash.writer import DataFlashWriter

__all__ = [
    "BUILTIN_IDS",
    "FMT_ID",
    "FMT_LENGTH",
    "FORMAT_CHARS",
    "HEAD1",
    "HEAD2",
    "LASTLOG",
    "LOG_NAME_RE",
    "MAX_LOG_ID",
    "MULTS",
    "PARAMS",
    "UNITS",
    "DataFlashWriter",
    "Field",
    "LogStore",
    "read_log",
    "read_log_fast",
    "read_units",
]
