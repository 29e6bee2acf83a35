"""Bounded, seeded fuzzing of hexa-sitl while it hovers.

Random bytes, truncated frames, bad CRCs, unknown message ids, absurd field values and a
flood from one peer: the vehicle keeps flying, keeps answering another peer, counts what
it rejected (SYS_STATUS errors fields) and its log reads back clean.
"""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from conftest import M

from sitl.dataflash import read_log

SEED = 20240611


def _frames(rng: np.random.Generator, sender: M.MAVLink) -> list[bytes]:
    """Valid frames of many kinds, each with an absurd or harmless content."""
    nan, inf = float("nan"), float("inf")
    msgs = [
        M.MAVLink_param_set_message(1, 1, b"ATC_RAT_RLL_P", nan, M.MAV_PARAM_TYPE_REAL32),
        M.MAVLink_param_set_message(1, 1, b"ATC_RAT_PIT_P", inf, M.MAV_PARAM_TYPE_REAL32),
        M.MAVLink_param_set_message(1, 1, b"ATC_RAT_YAW_P", -1e38, M.MAV_PARAM_TYPE_REAL32),
        M.MAVLink_param_set_message(1, 1, b"FRAME_CLASS", 2.5, M.MAV_PARAM_TYPE_INT32),
        M.MAVLink_param_set_message(1, 1, b"\xff\xfe\x00junk", 1.0, 200),
        M.MAVLink_param_request_read_message(1, 1, b"", 30000),
        M.MAVLink_rc_channels_override_message(1, 1, *([60000] * 8), *([3000] * 10)),
        M.MAVLink_rc_channels_override_message(1, 1, *([100] * 8)),
        M.MAVLink_manual_control_message(1, 32000, -32000, -5000, 20000, 0),
        M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, nan, nan, 0, 0, 0, 0, 0
        ),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, nan, inf, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, nan, -inf, 0, 0, 0, 0, 0
        ),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 1e30, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_PREFLIGHT_STORAGE, 0, 77, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_int_message(
            1, 1, 0, 65000, 0, 0, nan, nan, nan, nan, 2**31 - 1, -(2**31), nan
        ),
        M.MAVLink_set_mode_message(1, 0, 2**32 - 1),
        M.MAVLink_request_data_stream_message(1, 1, 200, 65535, 1),
        M.MAVLink_log_request_data_message(1, 1, 65535, 2**32 - 1, 2**32 - 1),
        M.MAVLink_log_request_list_message(1, 1, 65535, 0),
        M.MAVLink_file_transfer_protocol_message(
            0, 1, 1, bytes(rng.integers(0, 256, 251, dtype=np.uint8))
        ),
        M.MAVLink_file_transfer_protocol_message(0, 1, 1, bytes([1, 0, 7, 4, 250]) + bytes(246)),
        M.MAVLink_setup_signing_message(7, 7, [1] * 32, 0),  # another system: ignored
    ]
    out = []
    for m in msgs:
        out.append(m.pack(sender))
        sender.seq = (sender.seq + 1) % 256
    return out


def _attack(port: int, rng: np.random.Generator, flood_s: float) -> int:
    """Send the fuzz corpus then a flood; returns datagrams sent."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender = M.MAVLink(None, srcSystem=77, srcComponent=1)
    addr = ("127.0.0.1", port)
    sent = 0
    good = _frames(rng, sender)

    def send(b: bytes) -> None:
        nonlocal sent
        try:
            sock.sendto(b, addr)
            sent += 1
        except OSError:
            pass

    for _ in range(3):
        for frame in good:
            send(frame)
    for _ in range(300):  # random bytes, sometimes starting with a frame marker
        b = bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8))
        send(b if rng.random() < 0.5 else b"\xfd" + b)
    for _ in range(300):  # truncated frames
        f = good[int(rng.integers(len(good)))]
        send(f[: int(rng.integers(1, len(f)))])
    for _ in range(300):  # corrupted bytes (bad CRC or bad length)
        f = bytearray(good[int(rng.integers(len(good)))])
        i = int(rng.integers(1, len(f)))
        f[i] ^= int(rng.integers(1, 256))
        send(bytes(f))
    for _ in range(100):  # unknown message ids, several frames per datagram
        payload = bytes(rng.integers(0, 256, 20, dtype=np.uint8))
        msgid = int(rng.integers(60000, 2**24))
        hdr = bytes([0xFD, len(payload), 0, 0, 0, 77, 1]) + msgid.to_bytes(3, "little")
        send((hdr + payload + b"\x00\x00") * 3)
    # Flood: well-formed harmless requests as fast as this thread can send them.
    req = M.MAVLink_param_request_read_message(1, 1, b"ATC_RAT_RLL_P", -1).pack(sender)
    end = time.monotonic() + flood_s
    while time.monotonic() < end:
        for _ in range(100):
            send(req)
    sock.close()
    return sent


@pytest.mark.timeout(120)
def test_fuzz_while_hovering(start_sitl) -> None:
    s = start_sitl(speedup=10)
    pilot = s.client()
    other = s.client(source_system=254)
    default_p = pilot.param_get("ATC_RAT_RLL_P").param_value
    pilot.takeoff(climb_s=3.0)
    alt0 = pilot.wait("VFR_HUD").alt
    assert alt0 > 1.0

    rng = np.random.default_rng(SEED)
    result: dict[str, int] = {}
    t = threading.Thread(target=lambda: result.update(sent=_attack(s.port, rng, 3.0)))
    t.start()
    answered = 0
    while t.is_alive():
        if other.param_get("ATC_RAT_PIT_P", timeout=0.5) is not None:
            answered += 1
        pilot.recv(0.01)
    t.join()
    assert result["sent"] > 1000
    assert answered >= 2, "the other peer got no answers during the flood"

    # Still flying, same mode, parameters untouched.
    assert pilot.wait_sim(2.0)
    hb = pilot.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 2
    hud = pilot.wait("VFR_HUD")
    assert abs(hud.alt - alt0) < 2.0, (alt0, hud.alt)
    att = pilot.wait("ATTITUDE")
    assert abs(att.roll) < 0.2 and abs(att.pitch) < 0.2
    assert pilot.param_get("ATC_RAT_RLL_P").param_value == default_p
    st = pilot.wait("SYS_STATUS", lambda m: m.errors_count1 > 0)
    assert st.errors_count1 > 100  # bad frames
    assert st.errors_count3 > 10  # refused values
    assert st.errors_count4 > 50  # unknown ids
    assert st.errors_comm >= st.errors_count1 + st.errors_count3 + st.errors_count4

    assert s.stop() == 0
    logs = sorted((s.state_dir / "logs").glob("*.BIN"))
    data = read_log(logs[-1])
    for name, cols in data.items():
        for label, col in cols.items():
            if col.dtype.kind == "f":
                assert np.all(np.isfinite(col)), (name, label)
        if "TimeUS" in cols and name not in ("FMT", "FMTU", "UNIT", "MULT"):
            assert np.all(np.diff(cols["TimeUS"].astype(np.int64)) >= 0), name
    assert "PARM" in data
