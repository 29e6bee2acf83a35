"""The vehicle's directory of numbered logs and the logging parameters."""

from __future__ import annotations

import os
import re
from pathlib import Path

from sitl.dataflash.writer import DataFlashWriter
from sitl.fileio import atomic_write_text
from sitl.params import Param, declare

PARAMS = declare(
    Param(
        "LOG_BACKEND_TYPE",
        1,
        0,
        1,
        "",
        "Onboard log backend: 0 no log, 1 .bin files in the log directory",
        integer=True,
        values={0: "none", 1: "file"},
    ),
    Param(
        "LOG_DISARMED",
        0,
        0,
        1,
        "",
        "Log while disarmed too (1), or only from arming to disarming (0)",
        integer=True,
        values={0: "disabled", 1: "enabled"},
    ),
    Param(
        "LOG_FILE_MAX",
        50,
        2,
        500,
        "",
        "Most log files kept; the oldest are deleted when a new log starts",
        integer=True,
    ),
    Param(
        "LOG_RATE_DIV",
        1,
        1,
        100,
        "",
        "Write high-rate data records on every Nth control tick",
        integer=True,
    ),
    # Fault injection: a real autopilot whose log buffer fills (an SD card too slow for what
    # is logged, a SITL far faster than real time) drops stretches of its loop-rate records.
    Param(
        "SIM_LOG_HOLE_MS",
        0,
        0,
        1000,
        "ms",
        "Drop the high-rate log records for this long in every SIM_LOG_HOLE_S of vehicle time, "
        "as a full log buffer does (0: never)",
    ),
    Param(
        "SIM_LOG_HOLE_S",
        1.0,
        0.01,
        60.0,
        "s",
        "Period of the log holes of SIM_LOG_HOLE_MS",
    ),
    # A buffer fills while the vehicle does much at once and drains when it does less: the
    # holes can be kept to one stretch of the flight, so a manoeuvre flown again later is
    # logged whole (what a campaign's reflights are tested on).
    Param(
        "SIM_LOG_HOLE_END",
        0.0,
        0.0,
        1e6,
        "s",
        "Drop the records of SIM_LOG_HOLE_MS only before this vehicle time since boot (0: always)",
    ),
)

LOG_NAME_RE = re.compile(r"^(\d{8})\.BIN$")
LASTLOG = "LASTLOG.TXT"
MAX_LOG_ID = 65535  # MAVLink LOG_ENTRY ids are uint16; numbering wraps to 1 after this


class LogStore:
    """A directory of numbered logs, like ArduPilot's ``logs/``.

    Logs are ``00000001.BIN``, ``00000002.BIN``, ... and ``LASTLOG.TXT`` holds the number
    of the latest one, so numbering carries on across restarts and after logs are
    deleted. Starting a log deletes the oldest ones beyond ``max_files``.

    Parameters
    ----------
    directory : str or os.PathLike
        Where the logs live (created when needed), e.g. ``<vehicle dir>/logs``.
    max_files : int
        Most logs kept, the new one included (parameter ``LOG_FILE_MAX``).
    """

    def __init__(self, directory: str | os.PathLike, max_files: int = 50) -> None:
        self.directory = Path(directory)
        self.max_files = int(max_files)
        self._current: DataFlashWriter | None = None

    def path(self, log_id: int) -> Path:
        """Path of log ``log_id`` (whether or not it exists)."""
        return self.directory / f"{int(log_id):08d}.BIN"

    def ids(self) -> list[int]:
        """Numbers of the logs present, ascending."""
        if not self.directory.is_dir():
            return []
        out = []
        for entry in os.scandir(self.directory):
            m = LOG_NAME_RE.match(entry.name)
            if m and entry.is_file():
                out.append(int(m.group(1)))
        return sorted(out)

    def last_log_num(self) -> int:
        """Number of the latest log (0 when none was ever started here)."""
        try:
            text = (self.directory / LASTLOG).read_text().strip()
            n = int(text)
            if 1 <= n <= MAX_LOG_ID:
                return n
        except (OSError, ValueError):
            pass
        # Missing or damaged LASTLOG.TXT: carry on after the highest log present.
        ids = self.ids()
        return ids[-1] if ids else 0

    def list(self) -> list[tuple[int, int, float]]:
        """``(id, size in bytes, modification time)`` of every log, by ascending id."""
        out = []
        for log_id in self.ids():
            try:
                st = self.path(log_id).stat()
            except OSError:
                continue  # deleted meanwhile
            out.append((log_id, st.st_size, st.st_mtime))
        return out

    def _age_key(self, log_id: int, newest: int) -> int:
        # Order ids oldest first when numbering has wrapped: newest + 1 is the oldest.
        return (log_id - newest - 1) % MAX_LOG_ID

    def start_log(self, time_us: int = 0, flush_bytes: int = 1 << 16) -> DataFlashWriter:
        """Start the next numbered log and return its writer.

        Closes the log this store started before if it is still open, deletes the oldest
        logs so that at most ``max_files`` remain with the new one, records the new number
        in ``LASTLOG.TXT`` and creates the file.
        """
        if self._current is not None and not self._current.closed:
            self._current.close()
        self.directory.mkdir(parents=True, exist_ok=True)
        last = self.last_log_num()
        new = last + 1 if last < MAX_LOG_ID else 1
        others = [i for i in self.ids() if i != new]
        others.sort(key=lambda i: self._age_key(i, last))
        excess = len(others) - (self.max_files - 1)
        for log_id in others[: max(excess, 0)]:
            try:
                self.path(log_id).unlink()
            except FileNotFoundError:
                pass
        # The number is recorded before the file exists, so a crash in between skips a
        # number rather than reusing one.
        atomic_write_text(self.directory / LASTLOG, f"{new}\r\n")
        self._current = DataFlashWriter(self.path(new), flush_bytes=flush_bytes, time_us=time_us)
        return self._current

    @property
    def current(self) -> DataFlashWriter | None:
        """The writer of the log being written, if one is open."""
        if self._current is not None and self._current.closed:
            self._current = None
        return self._current

    def read(self, log_id: int, offset: int, count: int) -> bytes:
        """Up to ``count`` bytes of log ``log_id`` from ``offset`` (empty past the end)."""
        with open(self.path(log_id), "rb") as fh:
            fh.seek(offset)
            return fh.read(count)

    def erase_all(self) -> None:
        """Delete every log and ``LASTLOG.TXT``; numbering restarts at 1.

        Raises
        ------
        RuntimeError
            While a log started by this store is still being written.
        """
        if self.current is not None:
            raise RuntimeError("cannot erase logs while a log is being written")
        for log_id in self.ids():
            try:
                self.path(log_id).unlink()
            except FileNotFoundError:
                pass
        try:
            (self.directory / LASTLOG).unlink()
        except FileNotFoundError:
            pass
