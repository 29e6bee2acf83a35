"""hexa-sitl over UDP: heartbeat, modes, arming, RC overrides, message rates, shutdown."""

from __future__ import annotations

import subprocess
import sys

from conftest import M

from sitl.dataflash import read_log


def test_help_documents_options() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "sitl", "--help"], capture_output=True, text=True, timeout=30
    ).stdout
    for opt in (
        "--listen",
        "--out",
        "--speedup",
        "--seed",
        "--frame",
        "--state-dir",
        "--instance",
        "--signing-key-file",
    ):
        assert opt in out


def test_heartbeat_mode_and_arming(sitl) -> None:
    c = sitl.client()
    hb = c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    assert hb.type == M.MAV_TYPE_HEXAROTOR
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == 0  # STABILIZE
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_srcComponent() == 1

    # Throttle high in STABILIZE: arming refused with a reason.
    c.send_rc(1500, 1500, 1800, 1500)
    c.wait_sim(0.2)
    ack = c.arm()
    assert ack.result == M.MAV_RESULT_FAILED
    assert c.wait_text("throttle") is not None

    c.send_rc(1500, 1500, 1000, 1500)
    c.wait_sim(0.2)
    assert c.arm().result == M.MAV_RESULT_ACCEPTED
    hb = c.wait("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None and hb.system_status == M.MAV_STATE_ACTIVE
    assert c.disarm().result == M.MAV_RESULT_ACCEPTED
    assert c.wait("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    # Mode changes: DO_SET_MODE, the SET_MODE message, refusal of an unknown mode.
    assert c.set_mode(2).result == M.MAV_RESULT_ACCEPTED
    assert c.wait("HEARTBEAT", lambda m: m.custom_mode == 2)
    c.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9)
    ack = c.wait("COMMAND_ACK", lambda m: m.command == M.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert c.wait("HEARTBEAT", lambda m: m.custom_mode == 9)
    assert c.set_mode(7).result == M.MAV_RESULT_FAILED
    # SYSTEMID on the ground is refused by the vehicle (must be flying).
    assert c.set_mode(25).result == M.MAV_RESULT_FAILED
    assert c.command(31999).result == M.MAV_RESULT_UNSUPPORTED
    # COMMAND_INT takes the same path.
    c.mav.command_int_send(1, 1, 0, M.MAV_CMD_DO_SET_MODE, 0, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack.result == M.MAV_RESULT_ACCEPTED


def test_override_climbs_and_excitation(sitl) -> None:
    c = sitl.client()
    c.takeoff(climb_s=3.0)
    hud = c.wait("VFR_HUD")
    assert hud.alt > 1.0, hud
    rc = c.wait("RC_CHANNELS", lambda m: m.chan3_raw == 1500)
    assert rc.chan1_raw == 1500
    servo = c.wait("SERVO_OUTPUT_RAW")
    assert all(1000 <= getattr(servo, f"servo{i}_raw") <= 2000 for i in range(1, 7))
    assert servo.servo7_raw == 0  # hexa: six motors

    # Onboard excitation: SYSTEMID via mode change, back to ALT_HOLD via mode change.
    assert c.param_set("SID_AXIS", 7, M.MAV_PARAM_TYPE_INT32).param_value == 7
    assert c.set_mode(25).result == M.MAV_RESULT_ACCEPTED
    assert c.wait("HEARTBEAT", lambda m: m.custom_mode == 25)
    assert c.set_mode(2).result == M.MAV_RESULT_ACCEPTED
    assert c.wait("HEARTBEAT", lambda m: m.custom_mode == 2)

    # Releasing the override: the vehicle no longer sees the channels.
    c.rc = None
    c.mav.rc_channels_override_send(1, 1, *([0] * 8))
    assert c.wait("RC_CHANNELS", lambda m: m.chan3_raw == 0)
    # An override for another system is ignored.
    c.mav.rc_channels_override_send(7, 1, *([1700] * 8))
    c.wait_sim(0.3)
    assert c.wait("RC_CHANNELS").chan1_raw == 0


def test_message_intervals(sitl) -> None:
    c = sitl.client()
    att = M.MAVLINK_MSG_ID_ATTITUDE
    # 50 Hz ATTITUDE, counted over simulation time.
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, att, 20000).result == M.MAV_RESULT_ACCEPTED
    c.wait("ATTITUDE")
    times = []
    while len(times) < 60:
        m = c.wait("ATTITUDE", timeout=5)
        assert m is not None
        times.append(m.time_boot_ms)
    span = (times[-1] - times[0]) / 1000.0
    rate = (len(times) - 1) / span
    assert 40 < rate < 61, rate
    # Disable, then GET_MESSAGE_INTERVAL reports -1.
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, att, -1).result == M.MAV_RESULT_ACCEPTED
    c.wait_sim(0.3)
    c.conn.recv_match(type="ATTITUDE", blocking=False)
    assert c.wait("ATTITUDE", timeout=0.5) is None
    assert c.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, att).result == M.MAV_RESULT_ACCEPTED
    # Non-streamable message ids are refused.
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1000).result == M.MAV_RESULT_FAILED
    # REQUEST_DATA_STREAM: EXTRA1 at 2 Hz brings ATTITUDE back.
    c.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 2, 1)
    a = c.wait("ATTITUDE", timeout=5)
    b = c.wait("ATTITUDE", timeout=5)
    assert a is not None and b is not None and 400 <= b.time_boot_ms - a.time_boot_ms <= 600
    # NAMED_VALUE_FLOAT virtual controls, off by default, on request.
    nvf = M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, nvf, 100000).result == 0
    names = set()
    while len(names) < 4:
        m = c.wait("NAMED_VALUE_FLOAT", timeout=5)
        assert m is not None
        names.add(m.name)
    assert names == {"UP", "UQ", "UR", "UW"}
    # REQUEST_MESSAGE answers once (the message comes before the ACK).
    c.mav.command_long_send(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
    )
    av = c.wait("AUTOPILOT_VERSION", timeout=5)
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP


def test_two_peers_and_out(start_sitl) -> None:
    import socket

    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(10)
    out_port = listener.getsockname()[1]
    s = start_sitl("--out", f"127.0.0.1:{out_port}")
    a = s.client()
    b = s.client()
    assert a.param_get("ATC_RAT_RLL_P") is not None
    assert b.param_get("ATC_RAT_PIT_P") is not None
    # The --out peer gets telemetry without having sent anything.
    data, _ = listener.recvfrom(65535)
    mav = M.MAVLink(None)
    mav.robust_parsing = True
    msgs = mav.parse_buffer(data)
    assert msgs and msgs[0].get_srcSystem() == 1
    listener.close()


def test_sigterm_closes_log(sitl) -> None:
    c = sitl.client()
    c.send_rc(1500, 1500, 1000, 1500)
    c.wait_sim(0.2)
    assert c.arm().result == M.MAV_RESULT_ACCEPTED
    c.wait_sim(1.0)
    assert sitl.stop() == 0
    assert "log closed" in sitl.stderr()
    logs = sorted((sitl.state_dir / "logs").glob("*.BIN"))
    assert logs
    data = read_log(logs[-1])
    assert "PARM" in data and len(data) > 3
