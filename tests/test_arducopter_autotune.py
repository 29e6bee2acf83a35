"""The whole autotune loop on a real ArduCopter SITL (``HEXAGCS_ARDUCOPTER``), on roll,
and ArduPilot's own AutoTune flown by hexagcs on the same kind of vehicle.

``hexagcs --connect ADDR autotune MISSION``: a short SYSTEMID roll campaign, identification,
dominant pole placement for ArduCopter's AC_PID, the ATC_RAT_RLL_* gains uploaded and read
back, a verification flight (rate step and doublet in ACRO), and every setting the flights
changed back on the vehicle.
"""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from arducopter import MANUAL_THROTTLE_SPEEDUP, read_params

from hexagcs import paramfile
from hexagcs.errors import HexaError
from hexagcs.tune.ardupilot_autotune import run_ardupilot_autotune

MISSION = """
[mission]
name = "ac_autotune_test"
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
filter_hz = 15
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
filter_hz = 15
use = "validation"
"""

GAINS = ("ATC_RAT_RLL_P", "ATC_RAT_RLL_I", "ATC_RAT_RLL_D")
#: The manual-throttle flights (SYSTEMID from STABILIZE, steps in ACRO) hold the height on
#: the throttle stick from the ground.
SPEEDUP = MANUAL_THROTTLE_SPEEDUP


def test_autotune_command_identifies_tunes_uploads_and_verifies_roll(start_arducopter, tmp_path):
    sitl = start_arducopter(speedup=SPEEDUP)
    src = tmp_path / "ac_autotune_test.toml"
    src.write_text(MISSION)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "hexagcs.cli", "--connect", sitl.address, "--json"]
    r = subprocess.run(
        [*cmd, "autotune", str(src), "--out", str(out), "--robust-samples", "0"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads(r.stdout)
    assert summary["autopilot"].startswith("ArduCopter")
    roll = summary["axes"]["roll"]
    assert roll["fit"] >= 50 and roll["lam"] is not None, roll["warnings"]
    # AC_PID's parameters: the vehicle's target and error filters kept, its derivative
    # filter or twice it; the target's acceleration limit from the model, in ArduPilot's
    # documented range
    assert set(GAINS) <= set(roll["params"])
    assert roll["params"]["ATC_RAT_RLL_FLTT"] == 20.0 and roll["params"]["ATC_RAT_RLL_FLTE"] == 0.0
    assert roll["params"]["ATC_RAT_RLL_FLTD"] in (20.0, 40.0)
    assert 30000.0 <= roll["params"]["ATC_ACCEL_R_MAX"] <= 180000.0
    assert any(n.startswith("ATC_ACCEL_R_MAX") for n in roll["notes"]), roll["notes"]
    assert roll["kp"] > 0 and roll["ki"] > 0
    # the design flies (the discrete AC_PID against the model) as it promises
    # (45° or more; where no model of this flight gave one, at least the check's 30° and
    # the summary says the margin is short)
    pm = roll["margins"]["flown_pm_deg"]
    short = [w for w in roll["warnings"] if w.startswith("phase margin as flown")]
    assert pm >= 45 or (pm >= 30 and short), (pm, roll["warnings"])
    # the verification flight measured the step and the doublet in ACRO
    v = roll["verified"]
    assert 0.0 < v["rise_s"] < 0.3 and 0.0 <= v["overshoot_pct"] < 60.0, v
    assert 0.7 < v["doublet_peak_ratio"] < 1.6, v
    assert summary["timings"]["verify_flight_s"] > 5.0
    # on the vehicle: the new gains; on disk: the ones they replaced
    uploaded = (*GAINS, "ATC_RAT_RLL_FLTD", "ATC_ACCEL_R_MAX")
    on_vehicle = read_params(
        sitl.address, (*uploaded, "LOG_BITMASK", "ACRO_TRAINER", "FS_GCS_ENABLE")
    )
    for name in uploaded:
        assert math.isclose(on_vehicle[name], roll["params"][name], rel_tol=1e-5), name
    previous = paramfile.load(out / "previous.param")
    assert math.isclose(previous["ATC_RAT_RLL_P"], 0.135, rel_tol=1e-5)
    assert previous["ATC_ACCEL_R_MAX"] == 110000.0
    # what the two flights set for themselves is back
    assert on_vehicle["LOG_BITMASK"] == 180222
    assert on_vehicle["ACRO_TRAINER"] == 2 and on_vehicle["FS_GCS_ENABLE"] == 0
    verify_manifest = json.loads((out / "verify" / "manifest.json").read_text())
    assert verify_manifest["status"] == "complete"
    assert {d["manoeuvre"] for d in verify_manifest["datasets"]} == {"roll_step_up", "roll_doublet"}


YAW_MODEL = Path(__file__).parent / "data" / "arducopter_sitl_yaw_model.json"


def test_a_yaw_verification_flies_the_step_predicted_for_it(start_arducopter, tmp_path):
    """What is designed is what flies: gains designed on a yaw model of this SITL vehicle,
    uploaded and verified with a rate step in ACRO, overshoot within 5 points of the step
    predicted for the verification (the gains' AC_PID against the model, inside ACRO's
    shaping and attitude correction) and rise within 15 % of it. The design's own step
    overshoots far less: ACRO's attitude correction adds to it."""
    from hexagcs.autopilots import ArduCopter
    from hexagcs.ident.modelfile import load_model
    from hexagcs.tune.advice import design_vs_flight
    from hexagcs.tune.autotune import predicted_step, upload_and_verify
    from hexagcs.tune.pipeline import tune_axis

    profile = ArduCopter()
    sitl = start_arducopter(speedup=SPEEDUP)
    names = [*profile.rate_gain_names("yaw").names().values(), "SCHED_LOOP_RATE"]
    params = read_params(sitl.address, names)
    tu = tune_axis(
        "yaw",
        load_model(YAW_MODEL).continuous,
        profile.tuning_loop(params),
        autopilot="arducopter",
        settings=profile.controller_settings(params, "yaw"),
        overshoot_max=profile.design_overshoot_max["yaw"],
    )
    assert tu.params, tu.warnings
    _, verified = asyncio.run(
        upload_and_verify(
            sitl.address, tu.params, tmp_path, ["yaw"], {"yaw": tu.closed_loop}, profile
        )
    )
    flown = json.loads((tmp_path / "verify" / "manifest.json").read_text())["parameters"]
    predicted = predicted_step(tu, profile, {**flown, **tu.params})
    dv = design_vs_flight(tu.designed, verified["yaw"], predicted)
    assert dv["judged_against"] == "predicted", dv
    assert abs(dv["overshoot_gap_pts"]) <= 5.0, dv
    assert abs(dv["rise_ratio"] - 1.0) <= 0.15, dv
    assert verified["yaw"]["overshoot_pct"] - tu.designed["overshoot_pct"] > 10.0, dv


#: ArduPilot's AutoTune itself now and then gives up on this SITL ("Rate D Gain
#: Determination Failed"); a pilot flies it again, and so does this test (a fresh vehicle).
AUTOTUNE_TRIES = 3


def test_ardupilot_autotune_saves_its_roll_gains(start_arducopter, tmp_path):
    for n in range(AUTOTUNE_TRIES):
        sitl = start_arducopter(speedup=SPEEDUP)
        try:
            res = asyncio.run(
                run_ardupilot_autotune(sitl.address, tmp_path / f"at{n}", axes=["roll"])
            )
            break
        except HexaError as exc:
            # its own failure, said in one line with AutoTune's words, the gains untouched
            assert "AutoTune did not succeed" in str(exc) and "Failed" in str(exc), exc
            assert "\n" not in str(exc)
            sitl.stop()
    else:
        pytest.fail(f"ArduPilot's AutoTune failed {AUTOTUNE_TRIES} times")
    assert res["success"] and res["saved"], res["texts"][-5:]
    assert any(t.startswith("AutoTune: Roll complete") for t in res["texts"])
    # what it reported is what it saved, and it changed the gains it tunes
    assert res["after"] != res["before"]
    assert res["after"]["ATC_RAT_RLL_D"] != res["before"]["ATC_RAT_RLL_D"]
    assert res["after"]["ATC_ANG_RLL_P"] != res["before"]["ATC_ANG_RLL_P"]
    assert res["flight_s"] > res["tune_s"] > 10.0
    # the flight's own settings are back (AUTOTUNE_AXES is the mission's, and stays)
    back = read_params(sitl.address, ("FS_GCS_ENABLE", "DISARM_DELAY", "AUTOTUNE_AXES"))
    assert back["FS_GCS_ENABLE"] == 0 and back["DISARM_DELAY"] == 10
    assert back["AUTOTUNE_AXES"] == 1
