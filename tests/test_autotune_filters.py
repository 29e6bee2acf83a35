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


def test_the_hover_d_term_noise_leaves_out_the_manoeuvres(tmp_path):
    """The verification's D-term noise in hover is measured on batches clear of its steps
    and doublets (and the second after each): a step's edge above 20 Hz is the vehicle's
    motion, not noise. On ArduCopter's SITL the batches during the steps had made the hover
    figure 3-5 times larger, and which batches fell on a step moved it run to run."""
    import json

    import numpy as np

    from hexagcs.filters.joint.study import clear_of
    from hexagcs.filters.logdata import GyroBatch
    from hexagcs.tune.autotune_filters import manoeuvre_windows

    man = {"flights": [{"log": "flight1.bin", "windows": [
        {"manoeuvre": "roll_step_up", "start_us": 10_000_000, "end_us": 10_600_000},
        {"manoeuvre": "roll_doublet", "start_us": 14_000_000, "end_us": 17_000_000}]}]}  # fmt: skip
    (tmp_path / "manifest.json").write_text(json.dumps(man))
    windows = manoeuvre_windows(tmp_path, "flight1.bin")
    assert windows == [(10.0, 10.6), (14.0, 17.0)]
    assert manoeuvre_windows(tmp_path, "flight2.bin") == []
    batches = [
        GyroBatch(t0, 1000.0, np.zeros((1024, 3)), True)
        for t0 in (7.0, 9.5, 11.2, 12.8, 17.5, 18.1)
    ]
    # 9.5-10.5 overlaps the step, 11.2 starts within a second of its end, 17.5 of the doublet's
    assert [b.t0 for b in clear_of(batches, windows)] == [7.0, 12.8, 18.1]
    # too few left: all of them, rather than a figure from one batch
    assert clear_of(batches[1:3], windows) == batches[1:3]
