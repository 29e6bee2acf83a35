"""A ground station behind its vehicle catches up: stale state is skipped, answers are not.

A SITL at ``--speedup max`` streams about ten thousand messages a wall second; a ground
station on a loaded machine decodes fewer, and the kernel queues seconds of telemetry in
front of every command's answer. What the link does about it: each wake-up drains the
socket, and of a sender's state messages read together only the newest is decoded.
"""

from __future__ import annotations

import asyncio
import time

from conftest import M

from hexagcs.link.connection import LATEST_ONLY, MavConnection
from hexagcs.localsitl import LocalSitl
from hexagcs.tlog import TlogWriter
from hexagcs.vehicle import connect

_PACKERS: dict[int, object] = {}


def _frames(sysid: int, *msgs) -> list[bytes]:
    """Each message packed as its own frame by the sender ``sysid`` (one sequence each)."""
    mav = _PACKERS.setdefault(sysid, M.MAVLink(None, srcSystem=sysid, srcComponent=1))
    out = []
    for m in msgs:
        out.append(bytes(m.pack(mav)))
        mav.seq = (mav.seq + 1) % 256  # as MAVLink.send counts
    return out


def test_of_one_read_only_the_newest_state_is_decoded_and_every_answer_is(tmp_path):
    conn = MavConnection(tlog=TlogWriter(tmp_path / "t.tlog"))
    seen: list = []
    conn.subscribe(seen.append)
    att = [
        M.MAVLink_attitude_message(ms, 0.1 * k, 0, 0, 0, 0, 0) for k, ms in enumerate((10, 20, 30))
    ]
    ack = M.MAVLink_command_ack_message(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    text = M.MAVLink_statustext_message(6, b"hello")
    one, a, two, t, three = _frames(1, att[0], ack, att[1], text, att[2])
    other = _frames(2, M.MAVLink_attitude_message(15, 0, 0, 0, 0, 0, 0))[0]
    # Four datagrams read at once; the second holds two frames.
    conn.feed_datagrams([one, a + two, other, t + three])
    kinds = [(m.get_type(), m.get_srcSystem()) for m in seen]
    assert kinds == [
        ("COMMAND_ACK", 1),
        ("ATTITUDE", 2),
        ("STATUSTEXT", 1),
        ("ATTITUDE", 1),
    ]
    assert seen[-1].time_boot_ms == 30
    assert conn.stats.skipped == 2 and conn.stats.received == 6 and conn.stats.lost == 0
    assert conn.frame_counts[M.MAVLINK_MSG_ID_ATTITUDE] == 4  # what the vehicles streamed
    conn.close()
    # The tlog keeps every frame, skipped or not.
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tmp_path / "t.tlog"))
    types = []
    while (m := log.recv_match()) is not None:
        types.append(m.get_type())
    assert types.count("ATTITUDE") == 4


def test_one_datagram_at_a_time_is_all_decoded():
    conn = MavConnection()
    seen: list = []
    conn.subscribe(seen.append, ("ATTITUDE",))
    for ms in range(10, 60, 10):
        conn.feed(_frames(1, M.MAVLink_attitude_message(ms, 0, 0, 0, 0, 0, 0))[0])
    assert [m.time_boot_ms for m in seen] == [10, 20, 30, 40, 50]
    assert conn.stats.skipped == 0


def test_a_skipped_frame_with_a_bad_checksum_is_counted_bad():
    conn = MavConnection()
    one, two = _frames(1, *(M.MAVLink_attitude_message(ms, 0, 0, 0, 0, 0, 0) for ms in (1, 2)))
    broken = one[:-1] + bytes([one[-1] ^ 0xFF])
    conn.feed_datagrams([broken, two])
    assert conn.stats.bad == 1 and conn.stats.skipped == 0 and conn.stats.received == 1


def test_heartbeats_and_answers_are_never_skipped():
    assert M.MAVLINK_MSG_ID_HEARTBEAT not in LATEST_ONLY
    for name in ("COMMAND_ACK", "PARAM_VALUE", "STATUSTEXT", "LOG_DATA", "LOG_ENTRY"):
        assert getattr(M, f"MAVLINK_MSG_ID_{name}") not in LATEST_ONLY, name


def test_after_a_stall_the_ground_station_is_current_again(tmp_path):
    """The event loop is blocked for a wall second while the vehicle streams at full
    speed: the queued telemetry is drained in a few reads, decoding the newest of each,
    and a command sent then is answered at once, not after the backlog."""

    async def go(address: str) -> None:
        v = await connect(address, timeout=15)
        try:
            t = v.telemetry
            await t.wait_for(lambda tm: tm.clock.last_ms is not None, 10)
            decoded: list[int] = []
            v.subscribe(lambda m: decoded.append(m.time_boot_ms), ("ATTITUDE",))
            skipped0 = v.conn.stats.skipped
            time.sleep(1.0)  # the loop is stalled, as a loaded machine stalls it
            n0 = len(decoded)
            # Its answer is queued behind the backlog: by then the backlog is drained.
            await v.action.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            skipped = v.conn.stats.skipped - skipped0
            drained = len(decoded) - n0
            # A second of a fast vehicle's stream was queued; of each read's ATTITUDEs one
            # was decoded (the old link decoded all of them, one per loop turn).
            assert drained >= 1 and skipped > 20 * drained, (skipped, drained)
            # What is decoded next is the vehicle's present.
            assert decoded == sorted(decoded)
        finally:
            await v.close()

    with LocalSitl(speedup="max", state_dir=tmp_path / "vehicle") as sitl:
        asyncio.run(go(sitl.address))
