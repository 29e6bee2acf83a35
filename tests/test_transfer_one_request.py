"""The download engine against a vehicle that serves one request at a time.

ArduPilot's and PX4's LOG_REQUEST_DATA replace the transfer being served: a gap asked for
as it is noticed would end the stream there. Against a server that behaves so (in this
process, losing chunks on the way), the engine lets the stream run to the end, then fills
the gaps by running it again from the first one (moved on to the next gap when the stream
would take longer than a request to reach it), so that the file comes down whole, never
cut short by a request for a gap, and is not sent once more for every gap.
"""

from __future__ import annotations

import asyncio

import numpy as np

from hexagcs.link.transfer import MemorySink, Transfer

CHUNK = 90
SIZE = 200 * CHUNK * 10 + 17


class OneRequestServer:
    """Streams ``data`` from the offset of the latest request; a new request replaces the
    one being served (after a round trip of one loop pass). Loses ``loss`` of its chunks.
    Its loop passes are its clock (``now``, 2 ms a pass), which the engine runs on: what
    the engine decides then depends on the vehicle's time, not on the machine's load."""

    max_gaps = 64
    gap_size = CHUNK * 8
    one_request = True

    def __init__(self, data: bytes, loss: float, seed: int) -> None:
        self.data = data
        self.loss = loss
        self.rng = np.random.default_rng(seed)
        self.xfer: Transfer | None = None
        self.pending: tuple[int, int] | None = None
        self.sent_bytes = 0
        self.ranges_asked: list[tuple[int, int]] = []
        self.streams_asked: list[int] = []
        self.now = 0.0

    def stream_from(self, offset: int) -> None:
        self.streams_asked.append(offset)
        self.pending = (offset, len(self.data))

    def request_range(self, start: int, end: int) -> None:
        self.ranges_asked.append((start, end))
        self.pending = (start, end)

    async def serve(self) -> None:
        current: tuple[int, int] | None = None
        while True:
            await asyncio.sleep(0.002)
            self.now += 0.002
            if self.pending is not None:
                current, self.pending = self.pending, None
            if current is None:
                continue
            pos, end = current
            for _ in range(40):  # one pass of the vehicle's loop
                if pos >= end:
                    current = None
                    break
                chunk = self.data[pos : min(pos + CHUNK, end)]
                self.sent_bytes += len(chunk)
                if self.rng.random() >= self.loss:
                    self.xfer.feed(pos, chunk)
                pos += len(chunk)
            else:
                current = (pos, end)


def download(loss: float, seed: int) -> tuple[bytes, bytes, OneRequestServer, Transfer]:
    data = np.random.default_rng(seed).bytes(SIZE)
    server = OneRequestServer(data, loss, seed)
    sink = MemorySink(SIZE)

    async def go() -> Transfer:
        xfer = Transfer(SIZE, sink, idle_timeout=0.05, stall_timeout=10.0, clock=lambda: server.now)
        server.xfer = xfer
        task = asyncio.create_task(server.serve())
        try:
            await asyncio.wait_for(xfer.run(server), 60)
        finally:
            task.cancel()
        return xfer

    xfer = asyncio.run(go())
    return bytes(sink.data), data, server, xfer


def test_gaps_wait_for_the_stream_and_the_file_comes_down_whole() -> None:
    got, data, server, _ = download(loss=0.03, seed=5)
    assert got == data
    # No range request cut the stream: the gaps were asked for as streams from a gap on,
    # once the first had reached the end.
    assert server.ranges_asked == []
    assert len(server.streams_asked) > 1
    # Each run from a gap moves on to the next gap or ends: the file is not sent once
    # more for every gap (60 of them here).
    assert server.sent_bytes < 2.6 * SIZE, server.sent_bytes / SIZE


def test_without_loss_one_request_brings_the_whole_file() -> None:
    got, data, server, _ = download(loss=0.0, seed=6)
    assert got == data
    assert server.streams_asked == [0] and server.ranges_asked == []
    assert server.sent_bytes == SIZE
