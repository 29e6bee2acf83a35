"""The real lossy relay (``python -m hexagcs.link.relay``) in front of a vehicle, for tests."""

from __future__ import annotations

import contextlib
import re
import subprocess
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def lossy_relay(port: int, loss: float, seed: int) -> Iterator[str]:
    """The address (``udpout:HOST:PORT``) of a relay to 127.0.0.1:``port`` that drops
    ``loss`` of the frames each way, seeded."""
    relay = subprocess.Popen(
        [sys.executable, "-m", "hexagcs.link.relay", "--to", f"127.0.0.1:{port}"]
        + ["--loss", str(loss), "--seed", str(seed)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = relay.stdout.readline() if relay.stdout else ""
        m = re.search(r"udp ([0-9.]+):(\d+)", line)
        assert m, f"relay did not start: {line!r}"
        yield f"udpout:{m.group(1)}:{m.group(2)}"
    finally:
        relay.terminate()
        relay.wait(10)
