"""MAVLink 2 signing of hexa-sitl: key from a file, SETUP_SIGNING, rejections, replays."""

from __future__ import annotations

import hashlib
import time

import pytest
from conftest import Client, M

KEY_TEXT = "correct horse battery staple"
KEY = hashlib.sha256(KEY_TEXT.encode()).digest()


def _sig_rejected(c: Client, at_least: int = 0) -> int:
    """SYS_STATUS errors_count2 (signature rejections), once it reaches ``at_least``."""
    m = c.wait("SYS_STATUS", lambda m: m.errors_count2 >= at_least, timeout=5)
    assert m is not None, f"fewer than {at_least} signature rejections"
    return m.errors_count2


def _catch_up(c: Client, ref: Client, timeout: float = 10.0) -> None:
    """Read ``c`` until it has seen telemetry as recent as ``ref`` (being read) has.

    A client left unread fills its socket buffer with telemetry, and while the buffer
    is full the kernel drops whatever else arrives, such as the one PARAM_VALUE that
    announces a change.
    """
    end = time.monotonic() + timeout
    while c.boot_ms < ref.boot_ms and time.monotonic() < end:
        c.recv(0.1)
    assert c.boot_ms >= ref.boot_ms, "client did not catch up with the telemetry"


def _signed_client(sitl, key: bytes = KEY, accept_any: bool = False) -> Client:
    c = sitl.client(connect=False)
    # With accept_any the client reads the vehicle's frames whatever they are signed with.
    c.conn.setup_signing(
        key,
        sign_outgoing=True,
        allow_unsigned_callback=(lambda mav, mid: True) if accept_any else None,
    )
    assert c.connect() is not None
    return c


def test_key_file_accepts_signed_rejects_others(start_sitl, tmp_path) -> None:
    key_file = tmp_path / "key.txt"
    key_file.write_text(KEY_TEXT + "\n")
    s = start_sitl("--signing-key-file", str(key_file))

    # Without the key: telemetry and reads work, changes are rejected and counted.
    plain = s.client()
    assert plain.param_get("ATC_RAT_RLL_P") is not None
    before = _sig_rejected(plain)
    plain.mav.param_set_send(1, 1, b"ATC_RAT_RLL_P", 0.2, M.MAV_PARAM_TYPE_REAL32)
    assert plain.wait("PARAM_VALUE", lambda m: m.param_id == "ATC_RAT_RLL_P", 1.0) is None
    plain.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)
    assert plain.wait("COMMAND_ACK", timeout=1.0) is None
    plain.mav.rc_channels_override_send(1, 1, *([1700] * 8))
    assert _sig_rejected(plain, before + 3) >= before + 3

    # The right key: accepted; the vehicle signs what it sends.
    good = _signed_client(s)
    m = good.param_set("ATC_RAT_RLL_P", 0.2)
    assert m is not None and abs(m.param_value - 0.2) < 1e-6
    assert m.get_signed()

    # A wrong key: rejected.
    bad = _signed_client(s, hashlib.sha256(b"wrong").digest(), accept_any=True)
    bad.mav.param_set_send(1, 1, b"ATC_RAT_RLL_P", 0.3, M.MAV_PARAM_TYPE_REAL32)
    assert bad.wait("PARAM_VALUE", lambda m: m.param_id == "ATC_RAT_RLL_P", 1.0) is None

    # A replayed packet (captured, sent again later) is rejected. ``good`` was not read
    # while the wrong key was tried: let it drain first so that the answer to the first
    # send is not lost in its full socket buffer.
    _catch_up(good, bad)
    replay = M.MAVLink_param_set_message(1, 1, b"ATC_RAT_RLL_P", 0.25, M.MAV_PARAM_TYPE_REAL32)
    buf = replay.pack(good.mav)
    good.mav.seq = (good.mav.seq + 1) % 256
    good.conn.write(buf)
    assert (
        abs(good.wait("PARAM_VALUE", lambda m: m.param_id == "ATC_RAT_RLL_P").param_value - 0.25)
        < 1e-6
    )
    assert abs(good.param_set("ATC_RAT_RLL_P", 0.15).param_value - 0.15) < 1e-6
    before = _sig_rejected(good)
    good.conn.write(buf)
    assert _sig_rejected(good, before + 1) > before
    assert abs(good.param_get("ATC_RAT_RLL_P").param_value - 0.15) < 1e-6

    # SETUP_SIGNING from an unsigned peer cannot replace the key.
    before = _sig_rejected(good)
    plain.mav.setup_signing_send(1, 1, [1] * 32, 0)
    _sig_rejected(good, before + 1)
    assert good.param_get("ATC_RAT_RLL_P") is not None
    assert abs(good.param_set("ATC_RAT_RLL_P", 0.16).param_value - 0.16) < 1e-6


def test_setup_signing_persists(start_sitl, tmp_path) -> None:
    state = tmp_path / "vehicle"
    s = start_sitl(state_dir=state)
    c = s.client()
    c.mav.setup_signing_send(1, 1, list(KEY), 0)
    assert c.wait_text("Signing key set") is not None
    assert (state / "signing.json").exists()
    c.mav.param_set_send(1, 1, b"ATC_RAT_RLL_P", 0.2, M.MAV_PARAM_TYPE_REAL32)
    assert c.wait("PARAM_VALUE", lambda m: m.param_id == "ATC_RAT_RLL_P", 1.0) is None
    assert s.stop() == 0

    s = start_sitl(state_dir=state)
    good = _signed_client(s)
    assert abs(good.param_set("ATC_RAT_RLL_P", 0.2).param_value - 0.2) < 1e-6
    plain = s.client()
    plain.mav.param_set_send(1, 1, b"ATC_RAT_RLL_P", 0.3, M.MAV_PARAM_TYPE_REAL32)
    assert plain.wait("PARAM_VALUE", lambda m: m.param_id == "ATC_RAT_RLL_P", 1.0) is None
    # A signed all-zero key switches signing off.
    good.mav.setup_signing_send(1, 1, [0] * 32, 0)
    assert plain.wait_text("Signing disabled") is not None  # sent unsigned now
    assert abs(plain.param_set("ATC_RAT_RLL_P", 0.3).param_value - 0.3) < 1e-6
    assert not (state / "signing.json").exists()


OTHER_KEY = hashlib.sha256(b"another passphrase").digest()


def test_setup_signing_must_be_signed_with_the_current_key(start_sitl) -> None:
    s = start_sitl()
    owner = s.client()
    # Without a key anyone may set one, as in ArduPilot (docs/sitl.md: use a trusted link).
    owner.mav.setup_signing_send(1, 1, list(KEY), 0)
    assert owner.wait_text("Signing key set") is not None
    owner.conn.setup_signing(KEY, sign_outgoing=True)
    before = _sig_rejected(owner)

    rogue = s.client()
    rogue.mav.setup_signing_send(1, 1, list(OTHER_KEY), 0)
    wrong = _signed_client(s, OTHER_KEY, accept_any=True)
    wrong.mav.setup_signing_send(1, 1, list(OTHER_KEY), 0)
    _catch_up(owner, wrong)
    assert _sig_rejected(owner, before + 2) >= before + 2
    assert abs(owner.param_set("ATC_RAT_RLL_P", 0.17).param_value - 0.17) < 1e-6

    # Signed with the current key, SETUP_SIGNING replaces it.
    owner.mav.setup_signing_send(1, 1, list(OTHER_KEY), 0)
    _catch_up(wrong, owner)
    assert wrong.wait_text("Signing key set") is not None
    assert abs(wrong.param_set("ATC_RAT_RLL_P", 0.18).param_value - 0.18) < 1e-6
    owner.mav.param_set_send(1, 1, b"ATC_RAT_RLL_P", 0.19, M.MAV_PARAM_TYPE_REAL32)
    assert abs(wrong.param_get("ATC_RAT_RLL_P").param_value - 0.18) < 1e-6


@pytest.mark.parametrize("stop", ["sigterm", "kill"])
def test_captured_param_set_is_refused_after_a_restart(start_sitl, tmp_path, stop) -> None:
    key_file = tmp_path / "key.txt"
    key_file.write_text(KEY_TEXT + "\n")
    state = tmp_path / "vehicle"
    s = start_sitl("--signing-key-file", str(key_file), state_dir=state)
    good = _signed_client(s)
    captured = M.MAVLink_param_set_message(1, 1, b"ATC_RAT_RLL_P", 0.25, M.MAV_PARAM_TYPE_REAL32)
    frame = captured.pack(good.mav)
    good.mav.seq = (good.mav.seq + 1) % 256
    good.conn.write(frame)
    m = good.wait("PARAM_VALUE", lambda m: m.param_id == "ATC_RAT_RLL_P")
    assert m is not None and abs(m.param_value - 0.25) < 1e-6
    assert abs(good.param_set("ATC_RAT_RLL_P", 0.15).param_value - 0.15) < 1e-6
    if stop == "kill":
        s.proc.kill()  # no chance to save anything on the way out
        s.proc.wait(10)
    else:
        assert s.stop() == 0

    # The same key file again: a key already in use keeps what was accepted.
    s = start_sitl("--signing-key-file", str(key_file), state_dir=state)
    eve = s.client()
    before = _sig_rejected(eve)
    eve.conn.write(frame)
    assert _sig_rejected(eve, before + 1) > before
    assert abs(eve.param_get("ATC_RAT_RLL_P").param_value - 0.15) < 1e-6
    # A ground station with the key still gets in straight away.
    good = _signed_client(s)
    assert abs(good.param_set("ATC_RAT_RLL_P", 0.16, timeout=3).param_value - 0.16) < 1e-6
