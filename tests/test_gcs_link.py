"""Ground-station link: frames, ranges, addresses, tlog, connect, commands, no vehicle."""

from __future__ import annotations

import asyncio
import contextlib
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import free_udp_port
from pymavlink import mavutil

from hexagcs.errors import NoVehicleError, RefusedError, UsageError
from hexagcs.link import frames
from hexagcs.link.address import parse_address
from hexagcs.link.mav import M
from hexagcs.link.ranges import RangeSet
from hexagcs.localsitl import LocalSitl
from hexagcs.vehicle import connect


@contextlib.contextmanager
def silent_port() -> Iterator[int]:
    """A port held by a socket that never answers: heartbeats sent to "no vehicle" there
    cannot reach another test's vehicle or ground station that got the port meanwhile."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        yield s.getsockname()[1]


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalSitl]:
    with LocalSitl(speedup=20, state_dir=tmp_path_factory.mktemp("vehicle")) as s:
        yield s


def test_split_and_crc_match_pymavlink() -> None:
    tx = M.MAVLink(None, 1, 1)
    msgs = [
        M.MAVLink_log_data_message(3, 900, 90, bytes(range(90))),
        M.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3),
        M.MAVLink_log_data_message(3, 990, 5, bytes(5) + bytes(85)),  # trailing zeros cut
    ]
    bufs = []
    for m in msgs:
        bufs.append(m.pack(tx))
        tx.seq += 1
    data = b"junk" + b"".join(bufs)
    found, used, junk = frames.split(data + bufs[0][:7])
    assert [f.msgid for f in found] == [120, 0, 120] and junk == 4
    assert used == len(data)  # the truncated frame is left for the next read
    size = M.MAVLink_log_data_message.unpacker.size
    p0 = frames.payload_v2(data, found[0], size)
    assert p0 is not None and p0[7:] == bytes(range(90))
    p2 = frames.payload_v2(data, found[2], size)
    assert p2 is not None and len(p2) == size
    bad = bytearray(data)
    bad[found[0].start + 20] ^= 1
    assert frames.payload_v2(bad, found[0], size) is None
    assert frames._mcrf4xx_fallback(b"123456789") == frames.mcrf4xx(b"123456789", 0xFFFF)


def test_rangeset_against_a_bitmap() -> None:
    import random

    rng = random.Random(5)
    for _ in range(100):
        cover = [False] * 300
        r = RangeSet()
        for _ in range(30):
            s = rng.randrange(300)
            e = min(300, s + rng.randint(0, 30))
            r.add(s, e)
            cover[s:e] = [True] * (e - s)
        missing = [i for s, e in r.missing(0, 300) for i in range(s, e)]
        assert missing == [i for i in range(300) if not cover[i]]
        assert r.total == sum(cover)
        assert r.first_missing(0) == next((i for i in range(300) if not cover[i]), r.end)


def test_address_parsing() -> None:
    assert parse_address("udpout:127.0.0.1:14560") == ("udpout", "127.0.0.1", 14560, 0)
    assert parse_address("udpout:127.0.0.1:18570:14551").local_port == 14551
    assert str(parse_address("udpout:127.0.0.1:18570:14551")) == "udpout:127.0.0.1:18570:14551"
    assert parse_address("udp:0.0.0.0:14550").scheme == "udpin"
    assert parse_address("tcp:localhost:5760").scheme == "tcp"
    for bad in ("14560", "serial:/dev/tty:1", "udpout:host", "udpout:h:99999"):
        with pytest.raises(UsageError):
            parse_address(bad)


def test_connect_heartbeat_arm_disarm_mode_and_tlog(sitl: LocalSitl, tmp_path: Path) -> None:
    tlog = tmp_path / "s.tlog"

    async def go() -> None:
        v = await connect(sitl.address, timeout=5, tlog_path=tlog)
        try:
            tm = v.telemetry
            assert (v.target_system, v.target_component) == (1, 1)
            assert tm.mode_name == "STABILIZE" and not tm.armed
            # Our heartbeat reaches the vehicle: it keeps answering past its 1 s period.
            await tm.wait_for(lambda t: {"ATTITUDE", "SYS_STATUS"} <= t.seen, 3)
            t0 = tm.time_boot_ms
            await tm.wait_for(lambda t: t.time_boot_ms > t0 + 2000, 5)
            assert tm.heartbeat_age < 1.0 and tm.link.lost == 0
            assert tm.clock.speed > 5  # speedup 20

            await v.action.arm()
            assert tm.armed
            await v.action.disarm()
            assert not tm.armed
            await v.action.set_mode("ALT_HOLD")
            assert tm.mode_name == "ALT_HOLD"
            with pytest.raises(RefusedError, match="SystemID"):
                await v.action.set_mode("SYSTEMID")  # not flying: refused with the reason
            with pytest.raises(UsageError):
                await v.action.set_mode("NO_SUCH_MODE")
            await v.action.set_mode(0)
            # Throttle up in STABILIZE: arming refused with the pre-arm reason.
            v.manual.sticks.set(throttle=0.5)
            v.manual.send_once()
            await tm.wait_for(lambda t: t.rc_channels[2] == 1500, 3)
            with pytest.raises(RefusedError, match="throttle"):
                await v.action.arm()
            await v.action.arm(force=True)
            await v.action.disarm(force=True)
            await v.manual.stop()
            assert await v.action.command_long(M.MAV_CMD_DO_FLIGHTTERMINATION) == 3
        finally:
            await v.close()

    asyncio.run(go())
    log = mavutil.mavlink_connection(str(tlog))
    types = set()
    while (m := log.recv_match()) is not None:
        types.add(m.get_type())
    assert {"HEARTBEAT", "ATTITUDE", "COMMAND_LONG", "COMMAND_ACK", "STATUSTEXT"} <= types


def test_a_vehicle_slower_than_real_time_gets_its_own_time_to_confirm(tmp_path: Path) -> None:
    # At speedup 0.2 its HEARTBEAT, which alone shows the armed state, comes every 5 wall
    # seconds. Armed just after one, the next is 1 vehicle second (5 wall s) away: a
    # 1.5 s confirmation in wall time alone would give up first.
    async def go(address: str) -> None:
        v = await connect(address, timeout=15)
        try:
            tm = v.telemetry
            await tm.wait_for(lambda t: t.clock.last_ms is not None, 5)
            # The first heartbeat may have waited in the socket while connecting kept a
            # loaded machine busy; the one after it arrives as it is sent.
            for _ in range(2):
                assert await v.conn.wait_message(timeout=15, types=("HEARTBEAT",)) is not None
            t0 = time.monotonic()
            await v.action.arm(force=True, timeout=1.5)
            waited = time.monotonic() - t0
            assert tm.armed and waited > 1.5, waited
        finally:
            await v.close()

    with LocalSitl(speedup=0.2, state_dir=tmp_path / "vehicle") as slow:
        asyncio.run(go(slow.address))


def test_subscribe_sees_every_message(sitl: LocalSitl) -> None:
    async def go() -> None:
        v = await connect(sitl.address, timeout=5)
        seen: list[str] = []
        sub = v.subscribe(lambda m: seen.append(m.get_type()))
        only: list[float] = []
        v.subscribe(lambda m: only.append(m.roll), ("ATTITUDE",))
        try:
            await v.telemetry.wait_for(lambda t: len(only) >= 5, 5)
            sub.cancel()
            n = len(seen)
            await v.telemetry.wait_for(lambda t: len(only) >= 10, 5)
            assert {"ATTITUDE", "VFR_HUD"} <= set(seen) and len(seen) == n
        finally:
            await v.close()

    asyncio.run(go())


def test_no_vehicle_raises_within_the_timeout() -> None:
    async def go() -> None:
        with silent_port() as port, pytest.raises(NoVehicleError, match="no vehicle heartbeat"):
            await connect(f"udpout:127.0.0.1:{port}", timeout=0.5)

    t0 = time.monotonic()
    asyncio.run(go())
    assert time.monotonic() - t0 < 2.0


@pytest.mark.parametrize("scheme", ["udpout", "udpin"])
def test_cli_no_vehicle_exits_3(scheme: str, tmp_path: Path) -> None:
    t0 = time.monotonic()
    # udpin must bind the port itself (and sends nothing until a vehicle speaks); udpout
    # sends its heartbeats to a port a silent socket holds.
    with contextlib.ExitStack() as stack:
        port = free_udp_port() if scheme == "udpin" else stack.enter_context(silent_port())
        r = subprocess.run(
            [sys.executable, "-m", "hexagcs.cli", "--connect", f"{scheme}:127.0.0.1:{port}"]
            + ["status", "--timeout", "1"],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            timeout=30,
        )
    assert r.returncode == 3, r.stderr
    assert r.stderr.count("\n") == 1 and "no vehicle heartbeat" in r.stderr
    assert time.monotonic() - t0 < 15


def test_cli_bad_address_is_a_usage_error(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "--connect", "bogus", "status"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=30,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_cli_status_arm_disarm_mode(tmp_path: Path) -> None:
    # A vehicle of its own: the module's has seen RC overrides end, and armed it would
    # start its radio failsafe, land and disarm within one HEARTBEAT period.
    with LocalSitl(speedup=20, state_dir=tmp_path / "vehicle") as sitl:
        _cli_status_arm_disarm_mode(sitl, tmp_path)


def _cli_status_arm_disarm_mode(sitl: LocalSitl, tmp_path: Path) -> None:
    def hexagcs(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "hexagcs.cli", "--connect", sitl.address, *args],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            timeout=60,
        )

    import json

    r = hexagcs("status", "--json")
    assert r.returncode == 0, r.stderr
    st = json.loads(r.stdout)
    assert st["system"] == 1 and "roll" in st["attitude_deg"] and "loss_percent" in st["link"]
    assert hexagcs("mode", "STABILIZE").returncode == 0
    r = hexagcs("arm")
    assert r.stdout.strip() == "armed", r.stderr
    assert hexagcs("disarm", "--force").stdout.strip() == "disarmed"
    r = hexagcs("mode", "SYSTEMID")
    assert r.returncode == 4 and "SystemID" in r.stderr
    assert list((tmp_path / "hexagcs-logs").glob("*.tlog"))  # one per session
