"""``hexagcs autotune --filters`` against a real vibrating hexa-sitl: the gyro logged fast
on the identification flight, a notch and low-pass designed with the gains from it, both
uploaded and read back, the logging put back, and the verification flight measuring what
the filters did."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from hexagcs.campaigns.mission import load_mission
from hexagcs.localsitl import LocalSitl
from hexagcs.tune.autotune import autotune
from hexagcs.vehicle import connect

SMOKE = Path(__file__).parent.parent / "missions" / "smoke.toml"
VIBRATION = {
    # the rotors' fundamental and second harmonic; ArduPilot's second-order gyro low-pass
    "SIM_VIB_MOT_MAX": 20.0,
    "SIM_VIB_MOT_HMNC": 3,
    "SIM_VIB_MOT_MULT": 0.7,
    "INS_GYRO_FLT_ORD": 2,
}


def test_autotune_designs_filters_with_the_gains_and_measures_them(tmp_path):
    mission = tmp_path / "smoke.toml"
    extra = "".join(f"{k} = {v:g}\n" for k, v in VIBRATION.items())
    mission.write_text(
        SMOKE.read_text().replace("LAND_SPEED = 1.0\n", "LAND_SPEED = 1.0\n" + extra)
    )

    async def main():
        sitl = LocalSitl(speedup="max", state_dir=tmp_path / "vehicle", seed=3)
        sitl.start()
        address = await sitl.wait_ready()
        try:
            summary = await autotune(
                load_mission(mission), tmp_path / "out", address=address, robust_samples=0,
                filters=True,
            )  # fmt: skip
            v = await connect(address, timeout=15.0)
            try:
                names = [*summary["filters"]["design"]["params"], "INS_RAW_LOG_OPT"]
                onboard = {n: await v.param.get(n) for n in names}
            finally:
                await v.close()
            return summary, onboard
        finally:
            await asyncio.to_thread(sitl.stop)

    summary, onboard = asyncio.run(main())
    filt = summary["filters"]
    assert "error" not in filt, filt
    design = filt["design"]
    # the notch went up with the gains and reads back; the fast logging is put back
    assert onboard["INS_HNTCH_ENABLE"] == 1
    for name, value in design["params"].items():
        assert onboard[name] == pytest.approx(value, rel=1e-5, abs=1e-6), name
    assert onboard["INS_RAW_LOG_OPT"] == 0
    # every filter parameter changed, with its reason; the margin with the filters in the loop
    changed = {c["name"]: c for c in design["changes"]}
    assert {"INS_HNTCH_ENABLE", "INS_HNTCH_FREQ"} <= set(changed)
    assert all(c["reason"] for c in design["changes"])
    roll = design["axes"]["roll"]
    assert roll["margins"]["pm_deg"] >= 45.0, roll["margins"]
    assert summary["axes"]["roll"]["margins"]["flown_pm_deg"] == pytest.approx(
        roll["margins"]["pm_deg"]
    )
    # the verification flight: each motor harmonic 30 dB below its pre-filter level, the
    # predicted post-filter spectrum within 3 dB of the logged one at each peak
    verified = filt["verified"]
    motor = [p for p in verified["peaks"] if p["kind"].startswith("motor harmonic")]
    assert motor, verified["peaks"]
    assert all(p["attenuation_db"] >= 30.0 for p in motor), motor
    assert verified["prediction_check"]
    assert all(abs(c["difference_db"]) <= 3.0 for c in verified["prediction_check"])
    assert verified["dterm_noise"]["roll"]["from_post_filter_gyro"] is not None
