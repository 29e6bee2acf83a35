"""The angle stage on a real PX4 SITL (``HEXAGCS_PX4``): MC_ROLL_P designed around PX4's
own roll rate loop on a roll model of its SIH quad, uploaded and read back, and an angle
step flown with the sticks in STABILIZED, measured from the ULog's attitude and its
set-point (quaternions, turned into Euler angles by the reader) against the step the model
predicts."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import numpy as np
import pytest

ROLL_MODEL = Path(__file__).parent / "data" / "px4_sitl_roll_model.json"
#: As the other PX4 flights of the suite: the sticks keep up at 5x on a loaded machine.
SPEED = 5


@pytest.fixture(scope="module")
def px4_sitl(tmp_path_factory: pytest.TempPathFactory):
    from px4 import campaign_vehicle

    with campaign_vehicle(tmp_path_factory, "px4a", SPEED) as s:
        yield s


async def _read(address: str, names: list[str]) -> dict[str, float]:
    from hexagcs.vehicle import connect

    v = await connect(address, timeout=30)
    try:
        return {n: await v.param.get(n) for n in names}
    finally:
        await v.close()


def test_mc_roll_p_uploaded_and_flown_in_stabilized(px4_sitl, tmp_path):
    from hexagcs.autopilots import PX4
    from hexagcs.autopilots.loops import loop_model
    from hexagcs.ident.modelfile import load_model
    from hexagcs.tune.angle_stage import angle_stage, stage_params, verify_angles
    from hexagcs.tune.autotune import upload_and_verify
    from hexagcs.tune.pipeline import AxisTune

    profile = PX4()
    address = px4_sitl.address
    names = [*profile.rate_gain_names("roll").names().values(), "MC_ROLLRATE_MAX"]
    params = asyncio.run(_read(address, [*names, "MC_ROLL_P", "MPC_MAN_TILT_MAX"]))
    # PX4's own rate gains stay; only the angle P around them is designed and flown.
    k, p, i, d = (params[f"MC_ROLLRATE_{x}"] for x in "KPID")
    ctl = loop_model("px4").controller(k * p, k * i, k * d, "roll", rate_hz=250)
    plant = load_model(ROLL_MODEL).continuous
    tu = AxisTune(axis="roll", plant=plant.to_dict(), params=ctl.params("roll"), controller=ctl)
    stage = angle_stage({"roll": tu}, profile, params)
    roll = stage["roll"]
    assert roll.design is not None and roll.upload, roll.refused
    assert roll.step_deg > 0 and roll.design.margins.pm_deg >= 30.0
    gains = stage_params(stage)
    assert list(gains) == ["MC_ROLL_P"] and gains["MC_ROLL_P"] != params["MC_ROLL_P"]

    async def fly():
        await verify_angles(address, stage, tmp_path / "verify-angle", profile)

    asyncio.run(upload_and_verify(address, gains, tmp_path, [], {}, profile, also=fly))
    assert asyncio.run(_read(address, ["MC_ROLL_P"]))["MC_ROLL_P"] == pytest.approx(
        gains["MC_ROLL_P"], rel=1e-5
    )
    manifest = json.loads((tmp_path / "verify-angle" / "manifest.json").read_text())
    assert manifest["status"] == "complete"
    assert [x["manoeuvre"] for x in manifest["datasets"]] == ["roll_angle_step"]
    # The dataset's angle is the attitude PX4 logged, its target the set-point: both from
    # the quaternions (PX4 v1.15 logs no Euler set-point), in rad.
    z = np.load(tmp_path / "verify-angle" / "datasets" / "roll_angle_step.npz")
    step = math.radians(roll.step_deg)
    assert np.max(z["ref"]) == pytest.approx(step, rel=0.02)
    settled = z["angle"][z["ref"] > 0.9 * step][-20:]
    assert np.all(np.abs(settled - step) < 0.25 * step), np.degrees(settled)
    flown, predicted = roll.verified, roll.predicted
    assert flown["rise_s"] > 0 and math.isfinite(flown["overshoot_pct"]), flown
    assert predicted["rise_s"] > 0 and flown["verdict"], roll.as_dict()
