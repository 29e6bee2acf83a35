"""The download engine shared by the log protocol and MAVLink FTP.

The vehicle streams a file in chunks from an offset (LOG_REQUEST_DATA to the end, or FTP
burst reads); chunks lost on the way leave gaps. :class:`Transfer` records what arrived
in a :class:`~hexagcs.link.ranges.RangeSet`, writes each chunk where it belongs, asks for
a gap as soon as a later chunk shows it (not after a pause as MAVProxy does), asks again
for gaps whose answer was lost, restarts the stream when it goes quiet, and reports
progress. What to send is up to a :class:`Driver`.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from hexagcs.errors import FileFormatError, NoVehicleError
from hexagcs.link.ranges import RangeSet

TICK_S = 0.002
#: Bounds of the adaptive gap timeout (a few measured round trips).
MIN_GAP_TIMEOUT_S = 0.008


@dataclass(frozen=True)
class Progress:
    """Where a download stands."""

    done: int  # bytes received so far (including those of a resumed part)
    total: int  # bytes in the file
    rate: float  # bytes per second over the last second or so
    eta: float | None  # seconds left at that rate (None when unknown)

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total else 1.0


ProgressCallback = Callable[[Progress], None]


class Driver(Protocol):
    """What a protocol sends for a :class:`Transfer`."""

    #: Most gap requests outstanding at once.
    max_gaps: int
    #: Largest range one gap request asks for (bytes).
    gap_size: int

    def stream_from(self, offset: int) -> None:
        """Ask for the file from ``offset`` onwards."""

    def request_range(self, start: int, end: int) -> None:
        """Ask for ``[start, end)`` (at most ``gap_size`` bytes)."""


class Sink(Protocol):
    def write_at(self, offset: int, data: bytes) -> None: ...


class MemorySink:
    """Collects a transfer in memory."""

    def __init__(self, size: int) -> None:
        self.data = bytearray(size)

    def write_at(self, offset: int, data: bytes) -> None:
        self.data[offset : offset + len(data)] = data


class Transfer:
    """One file being received.

    Parameters
    ----------
    size : int
        Bytes in the file.
    sink : Sink
        Where chunks are written (``write_at(offset, data)``).
    received : RangeSet, optional
        What is already there (resuming a partial download).
    progress : callable, optional
        Called with a :class:`Progress` about ten times a second and at the end.
    exact_size : bool
        False when ``size`` is only the vehicle's estimate: the file may end earlier.
    gap_timeout : float
        Seconds after which a gap request without an answer is sent again, at most;
        once round trips have been measured, three of them (at least 8 ms).
    idle_timeout : float
        Seconds without any data after which the stream is asked for again.
    stall_timeout : float
        Seconds without any data after which the download fails.
    clock : callable, optional
        The time every timeout above is measured on (default ``time.monotonic``). A
        vehicle simulated in the same process passes its own clock, so that the engine's
        decisions follow the vehicle's time and not how busy the machine is.
    """

    def __init__(
        self,
        size: int,
        sink: Sink,
        received: RangeSet | None = None,
        progress: ProgressCallback | None = None,
        gap_timeout: float = 0.05,
        idle_timeout: float = 0.2,
        stall_timeout: float = 5.0,
        exact_size: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.clock = clock
        self.size = int(size)
        self.exact_size = exact_size
        self.sink = sink
        self.got = received if received is not None else RangeSet()
        self.progress = progress
        self.gap_timeout = gap_timeout
        self.idle_timeout = idle_timeout
        self.stall_timeout = stall_timeout
        self.driver: Driver | None = None
        self.hwm = self.got.end  # end of the highest chunk received
        self.done_bytes = self.got.total
        self._gaps: dict[int, float] = {}  # gap start → when it was last asked for
        self._last_gap_ask = 0.0
        self._skip: tuple[int, float] | None = None  # the gap a stream was moved to, when
        self._complete = asyncio.Event()
        self._error: Exception | None = None
        self.last_data = self.clock()
        self.last_stream = self.last_data
        self.last_progress = self.last_data  # the stream last moved the top up
        self.requests = 0  # gap and stream requests sent
        self.duplicates = 0
        self.rtt: float | None = None  # gap request to answer, smoothed
        self._rate_mark = (self.last_data, self.done_bytes)
        self.rate = 0.0
        if self.done_bytes >= self.size:
            self._complete.set()

    # -- input (called from the link's bulk handlers) -----------------------------

    def feed(self, offset: int, data: bytes) -> None:
        """A chunk of the file arrived."""
        end = offset + len(data)
        if end > self.size:
            if offset >= self.size:
                return
            data = data[: self.size - offset]
            end = self.size
        if not data:
            return
        now = self.clock()
        self.last_data = now
        one_request = getattr(self.driver, "one_request", False)
        if self.got.contains(offset, end):
            self.duplicates += 1
            if one_request:
                self._skip_held(end, now)
            return
        self.sink.write_at(offset, data)
        missing = sum(e - s for s, e in self.got.missing(offset, end))
        self.got.add(offset, end)
        self.done_bytes += missing
        if offset > self.hwm and self.driver is not None and not one_request:
            # A later chunk came first: what lies between is lost. Ask now. (A vehicle
            # that serves one request at a time would drop the stream for it: its gaps
            # wait until the stream has reached the end.)
            self._ask_gaps(self.hwm, offset, now)
        if end > self.hwm:
            self.hwm = end
            self.last_progress = now
        asked = self._gaps.pop(offset, None)
        if asked is None and self._skip is not None and self._skip[0] == offset:
            asked, self._skip = self._skip[1], None
        if asked is not None:
            rtt = now - asked
            self.rtt = rtt if self.rtt is None else 0.9 * self.rtt + 0.1 * rtt
        if self.done_bytes >= self.size:
            self._complete.set()

    def file_ends_at(self, offset: int) -> None:
        """The vehicle says the file ends at ``offset``: fail if that is short, unless the
        size was announced as an estimate (``exact_size`` False: ArduPilot's generated
        ``@PARAM/param.pck`` is shorter than the size its open reports)."""
        if not self.exact_size and offset < self.size:
            self.size = offset
            self.done_bytes = offset - sum(e - s for s, e in self.got.missing(0, offset))
            if self.done_bytes >= self.size:
                self._complete.set()
            return
        if offset < self.size and self._error is None:
            self._error = FileFormatError(
                f"the vehicle announced {self.size} bytes but the file ends at {offset}"
            )
            self._complete.set()

    def fail(self, exc: Exception) -> None:
        """End the transfer with ``exc`` (e.g. the vehicle refused)."""
        if self._error is None:
            self._error = exc
            self._complete.set()

    # -- requests --------------------------------------------------------------------

    def _ask_gaps(self, start: int, end: int, now: float) -> None:
        drv = self.driver
        assert drv is not None
        step = drv.gap_size
        for s in range(start, end, step):
            if len(self._gaps) >= drv.max_gaps:
                return
            e = min(s + step, end)
            drv.request_range(s, e)
            self._gaps[s] = now
            self.requests += 1

    def _service_gaps(self, now: float) -> None:
        drv = self.driver
        assert drv is not None
        if getattr(drv, "one_request", False):
            self._service_gaps_one_request(now)
            return
        timeout = self.gap_timeout
        if self.rtt is not None:
            timeout = min(max(3.0 * self.rtt, MIN_GAP_TIMEOUT_S), timeout)
        # Forget requests answered (by any chunk) and those too old: asked again below.
        for s, t in list(self._gaps.items()):
            if self.got.contains(s, s + 1) or now - t > timeout:
                del self._gaps[s]
        if len(self._gaps) >= drv.max_gaps:
            return
        for s, e in self.got.missing(0, min(self.hwm, self.size)):
            pos = s
            while pos < e:
                if len(self._gaps) >= drv.max_gaps:
                    return
                nxt = min(pos + drv.gap_size, e)
                if pos not in self._gaps:
                    drv.request_range(pos, nxt)
                    self._gaps[pos] = now
                    self.requests += 1
                pos = nxt

    def _skip_held(self, end: int, now: float) -> None:
        """A stream run again from a gap is sending what is here already: ask for it
        from the next gap instead (the request replaces the stream), once per round trip,
        rather than take the rest of the file again."""
        nxt = self.got.first_missing(end)
        if nxt >= min(self.hwm, self.size):
            return  # nothing missing ahead of it but what the stream brings next
        rtt = self.gap_timeout if self.rtt is None else max(self.rtt, MIN_GAP_TIMEOUT_S)
        if now - self._last_gap_ask < 2.0 * rtt:
            return
        if nxt - end < 2.0 * rtt * self.rate:
            return  # the stream reaches that gap sooner than a new request would
        self.driver.stream_from(nxt)
        self.requests += 1
        self._last_gap_ask = now
        self._skip = (nxt, now)  # its first chunk measures the round trip
        self.last_stream = now

    def _service_gaps_one_request(self, now: float) -> None:
        """A vehicle that serves one request at a time (ArduPilot: each LOG_REQUEST_DATA
        replaces the last): the stream runs to the end, then runs again from the first gap,
        asked only when the data has stopped coming."""
        if self.hwm < self.size:
            return
        if now - max(self.last_data, self._last_gap_ask) < self.idle_timeout:
            return
        for s, _e in self.got.missing(0, self.size):
            # From the gap on to the end, as the first request: a range request for the
            # same log went unanswered by ArduCopter once its stream had ended.
            self.driver.stream_from(s)
            self.requests += 1
            self._last_gap_ask = now
            self._skip = (s, now)
            return

    def _report(self, now: float, final: bool = False) -> None:
        t0, b0 = self._rate_mark
        if now - t0 >= 0.5:
            self.rate = (self.done_bytes - b0) / (now - t0)
            self._rate_mark = (now, self.done_bytes)
        if self.progress is not None:
            left = self.size - self.done_bytes
            eta = left / self.rate if self.rate > 0 else None
            self.progress(Progress(self.done_bytes, self.size, self.rate, 0.0 if final else eta))

    async def run(self, driver: Driver) -> None:
        """Drive the transfer to completion.

        Raises
        ------
        NoVehicleError
            When no data arrives for ``stall_timeout`` seconds.
        """
        self.driver = driver
        if not self._complete.is_set():
            self.last_data = self.last_progress = self.clock()
            first = self.got.first_missing(0)
            driver.stream_from(first)
            if getattr(driver, "one_request", False):
                # Its first chunk measures the round trip the skips ahead are paced by.
                self._skip = (first, self.last_data)
        self.last_stream = self.clock()
        last_report = 0.0
        while not self._complete.is_set():
            try:
                await asyncio.wait_for(self._complete.wait(), TICK_S)
            except TimeoutError:
                pass
            if self._complete.is_set():
                break
            now = self.clock()
            if now - self.last_data > self.stall_timeout:
                raise NoVehicleError(
                    f"download stalled: no data for {self.stall_timeout:g} s "
                    f"({self.done_bytes} of {self.size} bytes)"
                )
            stream_quiet = now - self.last_progress
            if stream_quiet > self.idle_timeout and now - self.last_stream > self.idle_timeout:
                # The stream stopped (its request or its last packets were lost): ask
                # from the highest chunk on; the gaps below are asked for separately,
                # so answers to those do not count as the stream moving.
                if self.hwm < self.size:
                    driver.stream_from(self.hwm)
                    self.requests += 1
                self.last_stream = now
            self._service_gaps(now)
            tick = getattr(driver, "on_tick", None)
            if tick is not None:
                tick(self, now)  # a driver that paces its own requests
            if now - last_report >= 0.1:
                self._report(now)
                last_report = now
        if self._error is not None:
            raise self._error
        self._report(self.clock(), final=True)

    def restart_stream(self) -> None:
        """Ask for the stream again from the highest chunk (e.g. a burst ended)."""
        if self.driver is not None and self.hwm < self.size:
            self.driver.stream_from(self.hwm)
            self.requests += 1
            self.last_stream = self.clock()
