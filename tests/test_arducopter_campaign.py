"""A short identification campaign on a real ArduCopter SITL (``HEXAGCS_ARDUCOPTER``):
SYSTEMID entered from STABILIZE at the hover throttle, LOG_BITMASK's fast-attitude bit
on for the flight and restored, the log downloaded byte for byte, datasets from RATE and
SIDD, and ``hexagcs ident`` on the campaign directory."""

from __future__ import annotations

import asyncio
import json

import numpy as np
from arducopter import MANUAL_THROTTLE_SPEEDUP

from hexagcs.campaigns.mission import parse_mission
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.cli import main
from hexagcs.vehicle import connect

MISSION = """
[mission]
name = "ac_test"
path = "onboard"
rate_hz = 100
angle_limit_deg = 20
altitude_m = 2.5
settle_s = 1
gap_s = 0.5
position_hold = true

[mission.params]
LAND_SPEED = 100
# RATE, ATT and the PIDs only (the campaign adds the fast-attitude bit): a small log
LOG_BITMASK = 4098

[[manoeuvre]]
name = "roll_rate_chirp"
axis = "roll"
input = "rate"
signal = "chirp"
amplitude = 30
f_start_hz = 1.0
f_stop_hz = 8.0
duration_s = 6
use = "estimation"

[[manoeuvre]]
name = "roll_rate_val"
axis = "roll"
input = "rate"
signal = "chirp"
amplitude = 30
f_start_hz = 1.5
f_stop_hz = 6.0
duration_s = 4
use = "validation"
"""


def test_systemid_campaign_log_and_datasets(start_arducopter, tmp_path, capsys):
    sitl = start_arducopter(speedup=MANUAL_THROTTLE_SPEEDUP)  # SYSTEMID from STABILIZE
    src = tmp_path / "ac_test.toml"
    src.write_text(MISSION)
    mission = parse_mission(MISSION, src)
    out = tmp_path / "camp"
    result = asyncio.run(run_campaign(mission, out, Options(address=sitl.address)))
    man = result.manifest
    assert man["status"] == "complete", (man.get("reason"), man.get("events"))
    assert man["autopilot"]["profile"] == "arducopter"
    flight = man["flights"][0]
    assert 0.1 < flight["hover_throttle"][0] < 0.6
    # the log that came down is the file the vehicle wrote (the last flight's: a chirp
    # whose records the SITL's log dropped is flown again)
    disk = sorted(sitl.logs_dir.glob("*.BIN"))[-1].read_bytes()
    assert (out / man["flights"][-1]["log"]).read_bytes() == disk
    for name, rec in man["records"].items():
        kept = next(f for f in rec["flights"] if f["flight"] == rec["kept"])
        assert kept["recorded"] == max(f["recorded"] for f in rec["flights"]), name
    # datasets: ArduCopter's normalised output in, body rate out, SIDD windows
    est = np.load(out / "datasets" / "roll_est.npz")
    assert str(est["u_unit"]) == "1" and float(est["hold_hz"]) > 300
    assert 0.01 < np.abs(est["u"]).max() < 1.0
    assert np.radians(5) < np.abs(est["y"]).max() < np.radians(200)
    assert np.abs(est["exc"]).max() > np.radians(25)  # the 30°/s chirp
    assert {d["manoeuvre"] for d in result.datasets} == {"roll_rate_chirp", "roll_rate_val"}

    async def bitmask():
        v = await connect(sitl.address, timeout=30)
        try:
            return await v.param.get("LOG_BITMASK", timeout=3.0, retries=5)
        finally:
            await v.close()

    assert asyncio.run(bitmask()) == 180222  # the vehicle's own value back
    assert main(["--json", "ident", str(out)]) == 0
    models = json.loads(capsys.readouterr().out)["models"]
    assert any(m["axis"] == "roll" and m["fit_sim"] > 50 for m in models)


def test_fast_gyro_campaign_logs_whole_batches_through_a_reboot(start_arducopter, tmp_path):
    """A campaign that logs the gyro fast (``autotune --filters``) on ArduCopter's SITL with
    motor vibration at 10x: the batch sampler switched on, the vehicle rebooted for it (it
    is allocated at boot; ArduCopter refuses to arm until then), every gyro batch whole,
    pre- and post-filter, the logger's dropped count read from the log, and the vehicle's
    own settings back after landing, without a reboot."""
    import dataclasses

    from arducopter import read_params

    from hexagcs.filters import logdata

    sitl = start_arducopter(speedup=MANUAL_THROTTLE_SPEEDUP)
    vibration = {"SIM_GYR1_RND": 1.0, "SIM_VIB_MOT_MAX": 250.0, "SIM_VIB_MOT_MULT": 1.0}

    async def shake():
        v = await connect(sitl.address, timeout=30)
        try:
            assert (await v.param.upload(vibration)).ok
        finally:
            await v.close()

    asyncio.run(shake())
    text = MISSION.split("[[manoeuvre]]")
    text = "[[manoeuvre]]".join(text[:2])  # the roll chirp alone
    mission = dataclasses.replace(parse_mission(text, tmp_path / "m.toml"), fast_gyro_log=True)
    out = tmp_path / "camp"
    # One flight: what is judged is the gyro batches, which the logger keeps whole where
    # it drops RATE records (a reflight of the chirp would reboot for them again).
    opts = Options(address=sitl.address, reflights=0)
    man = asyncio.run(run_campaign(mission, out, opts)).manifest
    assert man["status"] == "complete", (man.get("reason"), man.get("events"))
    assert len(man["flights"]) == 1
    assert "rebooted for INS_LOG_BAT_MASK (taken at boot)" in man["events"]
    assert man["restore"] == {} and man["parameters"]["INS_LOG_BAT_MASK"] == 1.0
    g = logdata.read(out / man["flights"][0]["log"])
    assert g.source == "batch sampler (ISBH/ISBD)"
    assert len(g.pre()) >= 2 and len(g.post()) >= 2
    assert all(len(b.xyz) == 1024 for b in g.batches)  # whole, whatever the logger dropped
    assert g.dropped is not None  # DSF read
    assert read_params(sitl.address, ["INS_LOG_BAT_MASK", "INS_LOG_BAT_OPT"]) == {
        "INS_LOG_BAT_MASK": 0.0,
        "INS_LOG_BAT_OPT": 0.0,
    }
