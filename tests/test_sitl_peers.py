"""Peer slots of hexa-sitl: ground stations that come and go, and heartbeat floods.

The ground station runs through ``hexagcs.cli.main`` in this process: every run opens its
own UDP socket on a new port, exactly as a separate ``hexagcs`` process does, so the
vehicle sees one new peer per run; a process start would only add seconds of imports.
"""

from __future__ import annotations

import hashlib
import json
import socket
import threading
import time

import pytest
from conftest import M, Sitl

from hexagcs import cli
from sitl.link.peers import MAX_PEERS


def _status(capsys: pytest.CaptureFixture, address: str, timeout: float = 5.0) -> int:
    """One ``hexagcs --connect ADDRESS status --json``; returns its exit code."""
    code = cli.main(
        ["--connect", address, "status", "--json", "--no-tlog", "--timeout", str(timeout)]
    )
    out = capsys.readouterr().out
    if code == 0:
        assert json.loads(out)["system"] == 1
    return code


def _ready(capsys: pytest.CaptureFixture, s: Sitl) -> str:
    address = f"udpout:127.0.0.1:{s.port}"
    s.wait_listening()  # the first start compiles the flight kernel
    assert _status(capsys, address, timeout=30) == 0, s.stderr()
    return address


class _HeartbeatFlood:
    """``n`` UDP sockets, each sending a ground-station HEARTBEAT every ``period`` s."""

    def __init__(self, port: int, n: int, period: float = 0.1) -> None:
        self.target = ("127.0.0.1", port)
        self.period = period
        self.socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
        self.packers = [M.MAVLink(None, srcSystem=100 + i, srcComponent=190) for i in range(n)]
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            for sock, mav in zip(self.socks, self.packers, strict=True):
                hb = M.MAVLink_heartbeat_message(
                    M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3
                )
                sock.sendto(hb.pack(mav), self.target)
                mav.seq = (mav.seq + 1) & 0xFF
                self.sent += 1
            self._stop.wait(self.period)

    def __enter__(self) -> _HeartbeatFlood:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)
        for sock in self.socks:
            sock.close()


def test_twenty_ground_station_runs_in_a_row(start_sitl, capsys) -> None:
    s = start_sitl()
    address = _ready(capsys, s)
    codes = [_status(capsys, address) for _ in range(20)]
    assert codes == [0] * 20, s.stderr()[-2000:]


def test_heartbeats_from_sixteen_ports_do_not_keep_ground_stations_out(start_sitl, capsys) -> None:
    s = start_sitl()
    address = _ready(capsys, s)
    with _HeartbeatFlood(s.port, MAX_PEERS) as flood:
        end = time.monotonic() + 5
        while flood.sent < 3 * MAX_PEERS and time.monotonic() < end:
            time.sleep(0.05)  # the flood has filled the table (the thread runs freely)
        assert flood.sent >= 3 * MAX_PEERS
        for _ in range(3):
            assert _status(capsys, address) == 0, s.stderr()[-2000:]
    assert "took the slot of" in s.stderr()


def test_a_signed_ground_station_keeps_its_slot_against_an_unsigned_flood(
    start_sitl, tmp_path
) -> None:
    key_file = tmp_path / "key.txt"
    key_file.write_text("peer slot passphrase\n")
    s = start_sitl("--signing-key-file", str(key_file))
    c = s.client(connect=False)
    c.conn.setup_signing(hashlib.sha256(b"peer slot passphrase").digest(), sign_outgoing=True)
    assert c.connect() is not None, s.stderr()
    att = M.MAVLINK_MSG_ID_ATTITUDE
    ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, att, 20_000)  # 50 Hz, default 10
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    with _HeartbeatFlood(s.port, 2 * MAX_PEERS, period=0.02) as flood:
        end = time.monotonic() + 10
        while "took the slot of" not in s.stderr() and time.monotonic() < end:
            c.recv(0.05)  # the flood is fighting over the other slots
        assert "took the slot of" in s.stderr()
        # Had the flood taken our slot, the vehicle would have forgotten our 50 Hz.
        assert c.wait("ATTITUDE") is not None
        start = c.boot_ms
        count = 0
        while c.boot_ms - start < 2000:
            m = c.wait("ATTITUDE", timeout=5)
            assert m is not None
            count += 1
        assert flood.sent > 4 * MAX_PEERS
    assert count >= 80, count  # 100 expected in 2 s of vehicle time at 50 Hz
