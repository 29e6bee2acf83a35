"""hexagcs against a real ArduCopter SITL (``HEXAGCS_ARDUCOPTER``): identification,
telemetry, parameters, arming.

One vehicle serves the module; its tests run in order.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

from hexagcs.autopilots import ArduCopter
from hexagcs.cli import main
from hexagcs.vehicle import connect


def run(coro):
    return asyncio.run(coro)


def test_identified_as_arducopter_with_telemetry_it_was_asked_for(arducopter_module):
    async def go():
        v = await connect(arducopter_module.address, timeout=30)
        try:
            await v.telemetry.wait_for(
                lambda t: {"ATTITUDE", "VFR_HUD", "SYS_STATUS", "LOCAL_POSITION_NED"} <= t.seen,
                20,
            )
            return v.profile, v.telemetry.autopilot, v.telemetry.mav_type
        finally:
            await v.close()

    profile, autopilot, mav_type = run(go())
    assert (autopilot, mav_type) == (3, 13), arducopter_module.output()
    assert isinstance(profile, ArduCopter)
    assert profile.label.startswith("ArduCopter 4.7.0-dev ("), profile.label


def test_status_command_names_the_autopilot(arducopter_module, tmp_path, capsys):
    argv = ["--connect", arducopter_module.address, "status", "--json", "--tlog-dir", str(tmp_path)]
    assert main(argv) == 0
    status = json.loads(capsys.readouterr().out)
    assert status["autopilot"] == "arducopter"
    assert status["autopilot_label"].startswith("ArduCopter 4.7.0")


def test_every_parameter_fetched_and_one_set_verified(arducopter_module):
    async def go():
        v = await connect(arducopter_module.address, timeout=30)
        try:
            values = await v.param.fetch_all(timeout=60)
            confirmed = await v.param.set("ATC_RAT_RLL_P", 0.14)
            reread = await v.param.get("ATC_RAT_RLL_P")
            return values, confirmed, reread
        finally:
            await v.close()

    values, confirmed, reread = run(go())
    assert len(values) == 1354
    assert abs(values["ATC_RAT_RLL_P"] - 0.135) < 1e-6
    assert abs(confirmed - 0.14) < 1e-6 and abs(reread - 0.14) < 1e-6


def test_arms_with_throttle_low_once_ready_and_overrides_only_the_sticks(arducopter_module):
    async def go():
        v = await connect(arducopter_module.address, timeout=30)
        seen = []
        sent = []  # (channels, armed when sent)
        orig = v.manual.send_channels

        def spy(channels):
            sent.append((list(channels), v.telemetry.armed))
            orig(channels)

        v.manual.send_channels = spy
        try:
            v.manual.sticks.set(throttle=0.5)
            v.manual.start(rate_hz=20, vehicle_time=True)
            await v.arm(ready_timeout=60, progress=seen.append)
            armed = v.telemetry.armed
            await v.action.disarm(force=True)
            return armed, seen, sent
        finally:
            await v.close()

    armed, seen, sent = run(go())
    assert armed
    assert seen and seen[-1].ready
    before = [c for c, was_armed in sent[:-1] if not was_armed]
    assert before and all(c[2] == 1000 for c in before), [c[:4] for c in before]  # throttle low
    # only the four stick channels: 5 (the mode switch) and up are left alone
    assert all(c[4:] == [65535] * 14 for c, _ in sent[:-1])
    assert sent[-1][0][:4] == [0, 0, 0, 0]  # released on closing


def test_campaign_check_against_the_connected_vehicle(arducopter_module, tmp_path, capsys):
    mission = Path(__file__).parent.parent / "missions" / "arducopter_hexa.toml"
    assert main(["campaign", "check", str(mission), "--connect", arducopter_module.address]) == 0
    # a doublet, and a chirp longer than SID_T_REC's 255 s: fine on hexa-sitl, not here
    text = mission.read_text().replace("duration_s = 12", "duration_s = 300", 1)
    text = text.replace('name = "yaw_rate_val"', 'name = "yaw_rate_val"\npulse_s = 0.5', 1)
    text = text.replace('signal = "chirp"\namplitude = 30\nf_start_hz = 0.7\nf_stop_hz = 4.0',
                        'signal = "doublet"\namplitude = 30\nf_start_hz = 0.7\nf_stop_hz = 4.0')  # fmt: skip
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    capsys.readouterr()
    assert main(["campaign", "check", str(bad), "--connect", arducopter_module.address]) == 4
    err = capsys.readouterr().err
    assert "SID_T_REC limit 255 s" in err and "chirps only" in err, err
