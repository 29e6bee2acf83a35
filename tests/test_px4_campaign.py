"""Campaigns on a real PX4 SITL (``HEXAGCS_PX4``): the excitation flown from the ground
with MANUAL_CONTROL sticks in ACRO, the ULog downloaded, the datasets cut from it, and
the logging profile and failsafes set for the flight and put back after it.

One vehicle (booted with the campaign's logging profile, see ``tests/px4.py``) serves the
module; its tests run in order.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hexagcs.autopilots.px4.profile import CAMPAIGN_LOG_PROFILE, PX4
from hexagcs.campaigns.mission import load_mission
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.vehicle import connect

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
#: SDLOG_PROFILE the vehicle carries before the campaign: PX4's default set.
OWN_LOG_PROFILE = 1.0
#: PX4_SIM_SPEED_FACTOR: half the fixture's usual, so that a loaded ground station's pauses
#: cost the sticks half as much vehicle time.
SPEED = 5


@pytest.fixture(scope="module")
def px4_campaign(tmp_path_factory: pytest.TempPathFactory):
    from px4 import campaign_vehicle

    with campaign_vehicle(tmp_path_factory, "px4c", SPEED) as s:
        yield s


async def _params(address: str, names: list[str], values: dict[str, float] | None = None):
    v = await connect(address, timeout=30)
    try:
        if values:
            report = await v.param.upload(values)
            assert report.ok, report.as_dict()
        return {n: await v.param.get(n) for n in names}
    finally:
        await v.close()


def test_campaign_flies_the_sticks_in_acro_and_cuts_datasets_from_the_ulog(px4_campaign, tmp_path):
    addr = px4_campaign.address
    # A vehicle whose SDLOG_PROFILE is its own (the default set): the campaign sets its
    # own for the flight and puts this one back.
    before = asyncio.run(
        _params(addr, ["SDLOG_PROFILE", "NAV_DLL_ACT", "NAV_RCL_ACT"],
                {"SDLOG_PROFILE": OWN_LOG_PROFILE})
    )  # fmt: skip
    mission = load_mission(MISSIONS / "px4_quadx.toml")
    res = asyncio.run(run_campaign(mission, tmp_path / "camp", Options(address=addr)))
    man = res.manifest
    assert res.status == "complete", (
        man["reason"],
        man.get("events"),
        px4_campaign.output()[-2000:],
    )
    flight = man["flights"][0]
    assert flight["log"] == "flight1.ulg"
    assert (tmp_path / "camp" / "flight1.ulg").read_bytes()[:7] == b"ULog\x01\x12\x35"[:7]
    # The flight's logging and failsafes were set, and the vehicle's own came back.
    assert man["parameters"]["SDLOG_PROFILE"] == CAMPAIGN_LOG_PROFILE
    assert man["failsafe"]["set"]["NAV_DLL_ACT"] == 3.0
    assert man["restored"]["SDLOG_PROFILE"] == OWN_LOG_PROFILE
    assert not man.get("restore")
    after = asyncio.run(_params(addr, list(before)))
    assert after == before
    # Every manoeuvre has its dataset, at the mission's rate, from records at the loop rate.
    names = [m.name for m in mission.manoeuvres]
    assert [d["manoeuvre"] for d in res.datasets] == names
    for name in names:
        z = np.load(tmp_path / "camp" / "datasets" / f"{name}.npz")
        assert float(z["rate_hz"]) == mission.rate_hz
        assert float(z["hold_hz"]) >= 200.0, name  # vehicle_torque_setpoint at the loop rate
        assert z["recorded"].mean() > 0.95, name
        assert np.std(z["u"]) > 0.005, name  # the torque set-point moved
        # the rate's noise spectrum from 50 Hz at the log's rate, which 100 Hz cannot hold
        assert z["noise_f"].size > 10 and z["noise_f"][0] >= 50.0, name
        assert np.all(z["noise_psd"] > 0), name
    # ACRO's sticks commanded the doublet's ±30°/s (the stick curve inverted), and the
    # vehicle's rate followed its set-point.
    for axis in ("roll", "pitch", "yaw"):
        z = np.load(tmp_path / "camp" / "datasets" / f"{axis}_rate_doublet.npz")
        ref = np.degrees(z["ref"])
        # The level the pulses held for 50 ms (a running median: the resampling to the
        # dataset's rate rings at a pulse's edges, and a ground station that paused
        # shortens a pulse it then skips ahead in).
        k = int(0.05 * mission.rate_hz)
        held = max(np.median(np.abs(ref[i : i + k])) for i in range(len(ref) - k))
        assert abs(held - 30.0) < 2.0, (axis, held)
        z = np.load(tmp_path / "camp" / "datasets" / f"{axis}_rate_chirp.npz")
        n = int(5.0 * mission.rate_hz)  # the sweep, before the hover mode takes over
        # PX4's default gains follow the sweep some 0.1 s late
        lags = range(int(0.2 * mission.rate_hz))
        c = max(np.corrcoef(z["ref"][: n - k], z["y"][k:n])[0, 1] for k in lags)
        assert c > 0.5, (axis, c)
    assert flight["drift_m"] < mission.max_drift_m
    assert math.isfinite(res.sim_s) and res.sim_s > 0


@pytest.mark.timeout(900)  # the design's pole search waits for a core on a loaded machine
def test_autotune_identifies_designs_uploads_and_verifies_the_roll_rate_loop(
    px4_campaign, tmp_path
):
    from hexagcs.ident.datafiles import read_campaign
    from hexagcs.tune.autotune import autotune
    from hexagcs.tune.pipeline import campaign_loop, campaign_profile

    addr = px4_campaign.address
    full = load_mission(MISSIONS / "px4_quadx.toml")
    # One axis keeps the design's pole search short; the others are flown the same way.
    mission = replace(full, manoeuvres=tuple(m for m in full.manoeuvres if m.axis == "roll"))
    names = ["MC_ROLLRATE_K", "MC_ROLLRATE_P", "MC_ROLLRATE_I", "MC_ROLLRATE_D"]
    before = asyncio.run(_params(addr, names))
    summary = asyncio.run(autotune(mission, tmp_path / "at", address=addr, robust_samples=0))
    roll = summary["axes"]["roll"]
    # Designed for PX4's RateControl at the loop rate its ULog held the torque at (SIH:
    # 250 Hz), not IMU_GYRO_RATEMAX's 800.
    assert summary["loop"] == {"rate_hz": 250.0, "out_max": 1.0, "autopilot": "px4"}
    # The UI's path (tune_campaign) designs for the same loop from the campaign directory.
    profile, params = campaign_profile(tmp_path / "at" / "campaign")
    sets, _ = read_campaign(tmp_path / "at" / "campaign")
    assert campaign_loop(profile, params, sets).rate_hz == 250.0
    assert profile.tuning_loop(params).rate_hz != 250.0  # IMU_GYRO_RATEMAX's, not the loop's
    # Scored with the gyro noise the campaign's log carries (SIH's roll: about 0.1 rad/s),
    # as the verification would measure the step, within the profile's bound.
    noise = summary["ident"]["roll"]["grey_box"]["gyro_noise_rad_s"]
    assert 0.03 < noise < 0.3, noise
    bound = PX4.noisy_overshoot_max["roll"]
    assert roll["noisy"]["overshoot_pct"] <= bound or any(
        "gyro's noise" in w for w in roll["warnings"]
    )
    gains = {e["name"]: e["new"] for e in summary["upload"]["params"]}
    assert summary["upload"]["ok"] and set(names) <= set(gains)
    # The ideal form: P 1, K the design's KP, I = KI/KP, D = KD/KP.
    assert gains["MC_ROLLRATE_P"] == 1.0
    assert gains["MC_ROLLRATE_K"] == pytest.approx(roll["kp"], rel=1e-6)
    assert gains["MC_ROLLRATE_I"] == pytest.approx(roll["ki"] / roll["kp"], rel=1e-6)
    # Read back from the vehicle: what was uploaded is what it flies (float32).
    after = asyncio.run(_params(addr, names))
    assert after != before
    for n in names:
        assert after[n] == pytest.approx(gains[n], rel=1e-6), n
    # Verified with a rate step in ACRO, measured from the verification's ULog.
    v = roll["verified"]
    assert math.isfinite(v["rise_s"]) and 0.0 < v["rise_s"] < 0.5, v
    assert math.isfinite(v["overshoot_pct"]), v
    assert (tmp_path / "at" / "verify" / "flight1.ulg").exists()
    # The angle P around the new rate loop went up with it and flew a STABILIZED step,
    # measured from the ULog's attitude and its set-point.
    angle = summary["angle"]["roll"]
    assert angle["uploaded"] and gains["MC_ROLL_P"] == pytest.approx(angle["p"], rel=1e-6)
    assert angle["verified"]["rise_s"] > 0 and angle["verified"]["verdict"], angle
    names.append("MC_ROLL_P")
    before["MC_ROLL_P"] = angle["previous"]
    asyncio.run(_params(addr, names, before))  # the next test's vehicle as booted


def test_a_group_flies_its_rate_chirps_at_once_with_a_dataset_per_axis(px4_campaign, tmp_path):
    """``missions/px4_quadx_fast.toml``: the three chirps in one flight of the sticks, then
    the three doublets in another; each manoeuvre gets its dataset from the shared window,
    each axis's torque set-point follows its own chirp and not the others'."""
    mission = load_mission(MISSIONS / "px4_quadx_fast.toml")
    res = asyncio.run(run_campaign(mission, tmp_path / "g", Options(address=px4_campaign.address)))
    man = res.manifest
    assert res.status == "complete", (man["reason"], man.get("events"))
    wins = {w["manoeuvre"]: (w["start_us"], w["end_us"]) for w in man["flights"][0]["windows"]}
    for flight in mission.flights():
        spans = {wins[m.name] for m in flight}
        assert len(spans) == 1, spans  # one window for the group
        (start, end), longest = spans.pop(), max(m.length_s for m in flight)
        assert end - start >= longest * 1e6 - 1, (start, end)
    chirps = {m.axis: m for m in mission.flights()[0]}
    sets = {ax: np.load(tmp_path / "g" / "datasets" / f"{m.name}.npz") for ax, m in chirps.items()}
    n = min(len(z["u"]) for z in sets.values())
    u = np.array([sets[ax]["u"][:n] for ax in ("roll", "pitch", "yaw")])
    assert np.max(np.abs(np.corrcoef(u)[np.triu_indices(3, 1)])) < 0.3, np.corrcoef(u)
    for ax, z in sets.items():
        assert z["recorded"].mean() > 0.95, ax
        k = int(4.0 * mission.rate_hz)  # within the sweep: the rate follows its set-point
        lags = range(int(0.2 * mission.rate_hz))
        c = max(np.corrcoef(z["ref"][: k - j], z["y"][j:k])[0, 1] for j in lags)
        assert c > 0.5, (ax, c)
