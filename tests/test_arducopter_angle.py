"""The angle stage on a real ArduCopter SITL (``HEXAGCS_ARDUCOPTER``): roll rate gains and
the angle P designed on a roll model of this SITL vehicle, uploaded and read back, and an
angle step flown with the sticks in STABILIZE, measured against the step the model
predicts inside AC_AttitudeControl's shaping (ATC_INPUT_TC, the feed-forward,
ATC_ACCEL_R_MAX)."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

from arducopter import MANUAL_THROTTLE_SPEEDUP, read_params

ROLL_MODEL = Path(__file__).parent / "data" / "arducopter_sitl_roll_model.json"
SHAPING = ("ATC_INPUT_TC", "ATC_RATE_FF_ENAB", "ATC_ACCEL_R_MAX", "ATC_RATE_R_MAX")


def test_angle_p_uploaded_and_flown_in_stabilize(start_arducopter, tmp_path):
    from hexagcs.autopilots import ArduCopter
    from hexagcs.ident.modelfile import load_model
    from hexagcs.tune.angle_stage import (
        OVERSHOOT_AGREE_PCT,
        RISE_AGREE_SHARE,
        angle_stage,
        stage_params,
        verify_angles,
    )
    from hexagcs.tune.autotune import upload_and_verify
    from hexagcs.tune.pipeline import tune_axis

    profile = ArduCopter()
    sitl = start_arducopter(speedup=MANUAL_THROTTLE_SPEEDUP)
    names = [*profile.rate_gain_names("roll").names().values(), "SCHED_LOOP_RATE", *SHAPING]
    params = read_params(sitl.address, [*names, "ATC_ANG_RLL_P"])
    tu = tune_axis(
        "roll",
        load_model(ROLL_MODEL).continuous,
        profile.tuning_loop(params),
        autopilot="arducopter",
        settings=profile.controller_settings(params, "roll"),
    )
    assert tu.params, tu.warnings
    stage = angle_stage({"roll": tu}, profile, {**params, **tu.params})
    roll = stage["roll"]
    assert roll.design is not None, roll.refused
    # ArduCopter's angle loop as it runs: the lag of ATC_INPUT_TC with its rate fed forward
    assert roll.form.input_tc == params["ATC_INPUT_TC"] > 0 and roll.form.feedforward
    assert 3.0 <= roll.design.p <= 12.0 and roll.design.margins.pm_deg >= 30.0
    gains = {**tu.params, **stage_params(stage)}

    async def fly():
        await verify_angles(sitl.address, stage, tmp_path / "verify-angle", profile)

    asyncio.run(upload_and_verify(sitl.address, gains, tmp_path, [], {}, profile, also=fly))
    on_vehicle = read_params(sitl.address, ["ATC_ANG_RLL_P", "ATC_RAT_RLL_P"])
    assert math.isclose(on_vehicle["ATC_ANG_RLL_P"], gains["ATC_ANG_RLL_P"], rel_tol=1e-5)
    assert math.isclose(on_vehicle["ATC_RAT_RLL_P"], gains["ATC_RAT_RLL_P"], rel_tol=1e-5)
    # the step flew in STABILIZE and was measured against its prediction
    manifest = json.loads((tmp_path / "verify-angle" / "manifest.json").read_text())
    assert manifest["status"] == "complete"
    assert [d["manoeuvre"] for d in manifest["datasets"]] == ["roll_angle_step"]
    flown, predicted = roll.verified, roll.predicted
    assert flown["rise_s"] > 0 and flown["overshoot_pct"] >= 0, flown
    assert abs(flown["overshoot_pct"] - predicted["overshoot_pct"]) <= OVERSHOOT_AGREE_PCT, roll
    assert abs(flown["rise_s"] - predicted["rise_s"]) <= RISE_AGREE_SHARE * predicted["rise_s"]
