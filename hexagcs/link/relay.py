"""A lossy UDP relay between a ground station and a vehicle, for tests and benchmarks.

``python -m hexagcs.link.relay --to 127.0.0.1:14560 --loss 0.1 --seed 1`` listens on a
free port of 127.0.0.1 (printed as ``relay listening on udp HOST:PORT``), forwards what a
ground station sends there to the vehicle and the vehicle's answers back, dropping each
MAVLink frame (not each datagram: a datagram carries several) with probability
``--loss`` in each direction, from a seeded generator so that runs repeat.
"""

from __future__ import annotations

import argparse
import random
import select
import signal
import socket
import sys
from collections.abc import Sequence

from hexagcs.link import frames as fr


def _hostport(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return (host or "127.0.0.1", int(port))


def thin(data: bytes, loss: float, rng: random.Random) -> bytes:
    """``data`` with each complete frame dropped with probability ``loss``."""
    frames, used, _ = fr.split(data)
    kept = [data[f.start : f.end] for f in frames if rng.random() >= loss]
    return b"".join(kept)


class Relay:
    """Forward datagrams both ways, thinning each direction.

    Parameters
    ----------
    listen : tuple
        Where the ground station sends to.
    target : tuple
        The vehicle's address.
    loss_up, loss_down : float
        Frame loss towards the vehicle and towards the ground station.
    seed : int
        Seed of the loss pattern.
    """

    def __init__(
        self,
        listen: tuple[str, int],
        target: tuple[str, int],
        loss_up: float,
        loss_down: float,
        seed: int = 0,
    ) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for s in (self.front, self.back):
            for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
                s.setsockopt(socket.SOL_SOCKET, opt, 4 << 20)
        self.front.bind(listen)
        self.back.connect(target)
        self.address = self.front.getsockname()
        self.loss_up, self.loss_down = loss_up, loss_down
        self.rng_up, self.rng_down = random.Random(seed), random.Random(seed + 1)
        self.client: tuple[str, int] | None = None
        self.running = True

    def run(self) -> None:
        while self.running:
            try:
                ready, _, _ = select.select([self.front, self.back], [], [], 0.5)
            except InterruptedError:
                continue
            for s in ready:
                try:
                    if s is self.front:
                        data, self.client = s.recvfrom(65535)
                        out = thin(data, self.loss_up, self.rng_up)
                        if out:
                            self.back.send(out)
                    else:
                        data = s.recv(65535)
                        out = thin(data, self.loss_down, self.rng_down)
                        if out and self.client is not None:
                            self.front.sendto(out, self.client)
                except OSError:
                    pass  # e.g. the vehicle is not there yet: a lost datagram


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hexagcs.link.relay", description=__doc__)
    p.add_argument("--listen", default="127.0.0.1:0", metavar="HOST:PORT")
    p.add_argument("--to", required=True, metavar="HOST:PORT", help="the vehicle")
    p.add_argument("--loss", type=float, default=0.1, help="frame loss each way (0…1)")
    p.add_argument("--loss-up", type=float, help="loss towards the vehicle (default --loss)")
    p.add_argument("--loss-down", type=float, help="loss towards the ground (default --loss)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    up = a.loss if a.loss_up is None else a.loss_up
    down = a.loss if a.loss_down is None else a.loss_down
    relay = Relay(_hostport(a.listen), _hostport(a.to), up, down, a.seed)

    def stop(signum: int, frame: object) -> None:
        relay.running = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    host, port = relay.address
    print(f"relay listening on udp {host}:{port}", flush=True)
    relay.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
