"""The angle step on a real hexa-sitl flies as predicted: the angle P designed on the
vehicle's exact linearisation around Table 4.1's roll rate loop, uploaded, and a step flown
in STABILIZE right after take-off, while its altitude hold still bounces; the throttle the
pilot path holds there is the hover's, and the step's overshoot is the predicted one."""

from __future__ import annotations

import asyncio
import json

import pytest
from test_tune_angle_stage import _sitl_axis

from hexagcs.autopilots import HexaSitl
from hexagcs.localsitl import LocalSitl
from hexagcs.tune.angle_stage import (
    OVERSHOOT_AGREE_PCT,
    RISE_AGREE_SHARE,
    angle_stage,
    stage_params,
    verify_angles,
)
from hexagcs.tune.autotune import upload_and_verify
from sitl.core import SimCore


def test_angle_step_flies_its_prediction_at_the_hover_throttle(tmp_path):
    tu, _, _, params = _sitl_axis()
    profile = HexaSitl()
    stage = angle_stage({"roll": tu}, profile, params)
    gains = stage_params(stage)
    assert stage["roll"].step_deg > 0 and list(gains) == ["ATC_ANG_RLL_P"]

    async def main():
        sitl = LocalSitl(speedup="max", state_dir=tmp_path / "vehicle", seed=5)
        sitl.start()
        address = await sitl.wait_ready()

        async def fly():
            await verify_angles(address, stage, tmp_path / "verify-angle", profile)

        try:
            await upload_and_verify(address, gains, tmp_path, [], {}, profile, also=fly)
        finally:
            await asyncio.to_thread(sitl.stop)

    asyncio.run(main())
    flight = json.loads((tmp_path / "verify-angle" / "manifest.json").read_text())
    assert flight["status"] == "complete", flight.get("reason")
    # Read over a steady stretch of the altitude hold, not at the turning points of its
    # bounce (0.6 and 0.8 in flights before): within 5 points of Uw of the trim, a climb
    # of under 0.4 m/s by the end of a 2 s step.
    trim = SimCore(params).trim.u_w / 100.0
    assert flight["flights"][0]["hover_throttle"] == pytest.approx([trim], abs=0.05), flight
    roll = stage["roll"]
    flown, predicted = roll.verified, roll.predicted
    assert abs(flown["overshoot_pct"] - predicted["overshoot_pct"]) <= OVERSHOOT_AGREE_PCT, roll
    assert abs(flown["rise_s"] - predicted["rise_s"]) <= RISE_AGREE_SHARE * predicted["rise_s"]
    assert flown["verdict"] == "flew as designed"
