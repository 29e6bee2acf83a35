"""Campaigns end to end against a real hexa-sitl: both paths, resume, safety abort."""

import asyncio
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal as sps

from hexagcs.campaigns.mission import load_mission, parse_mission
from hexagcs.campaigns.runner import CampaignAborted, Options, run_campaign
from hexagcs.errors import FileFormatError
from hexagcs.ident import identify
from hexagcs.ident.datafiles import read_campaign

MISSIONS = Path(__file__).parent.parent / "missions"
SMOKE = MISSIONS / "smoke.toml"


def _run(mission, out, **kw):
    return asyncio.run(run_campaign(mission, out, Options(**kw)))


def _band_fraction(x, fs, lo, hi):
    f, p = sps.welch(x - np.mean(x), fs=fs, nperseg=min(512, len(x)))
    return np.sum(p[(f >= lo) & (f <= hi)]) / np.sum(p)


def test_smoke_onboard_via_cli(tmp_path):
    out = tmp_path / "c"
    cp = subprocess.run(
        [
            sys.executable,
            "-m",
            "hexagcs.cli",
            "campaign",
            "run",
            str(SMOKE),
            "--out",
            str(out),
            "--speedup",
            "20",  # bounded: at max a busy machine stretches command round trips in vehicle time
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert cp.returncode == 0, cp.stderr
    summary = json.loads(cp.stdout)
    assert summary["status"] == "complete" and summary["done"] == ["roll_chirp", "roll_doublet"]
    # 15 % at the output keeps the rotors linear: nothing sat at the ±100 % limit.
    assert summary["warnings"] == []
    man = json.loads((out / "manifest.json").read_text())
    assert man["software"]["hexagcs"] and man["seed"] == 3
    assert man["parameters"]["SID_POSHOLD"] == 1.0
    assert set(man["truth"]) == {"roll", "pitch", "yaw"}
    flight = man["flights"][0]
    # a log that kept every record: nothing flown again, each manoeuvre's one flight kept
    assert [f["number"] for f in man["flights"]] == [1]
    assert man["records"] == {
        name: {"flights": [{"flight": 1, "recorded": 1.0}], "kept": 1}
        for name in ("roll_chirp", "roll_doublet")
    }
    # under 33 s of simulated flight: 30 s, and the 3 s the campaign hovers to measure the
    # thrust left and the wind before it excites anything
    assert flight["sim_s"] < 33.0
    assert flight["drift_m"] < 15.0
    assert (out / flight["log"]).stat().st_size > 10_000
    assert (out / "session1.tlog").stat().st_size > 1000
    est = np.load(out / "datasets" / "roll_est.npz")
    rate = float(est["rate_hz"])
    assert _band_fraction(est["exc"], rate, 0.2, 4.5) > 0.8
    # 15 % on the roll output: the vehicle answers with roll swings of several degrees.
    assert np.ptp(est["angle"]) > np.radians(8)
    assert np.load(out / "datasets" / "roll_val.npz")["u"].size > 2.0 * rate
    # The roll ARX model from these records against the simulator's exact hover dynamics,
    # over the chirp's band (its continuous form corrected for the 60 Hz hold of u).
    ident = subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "ident", str(out), "--structure", "arx", "--json"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert ident.returncode == 0, ident.stderr
    (arx,) = json.loads(ident.stdout)["models"]
    assert arx["axis"] == "roll" and arx["structure"] == "arx" and arx["continuous"]["delay"] > 0
    sets, truths = read_campaign(out)
    est, val = sets["roll"]
    r = identify(est, "arx", validation=val, truth=truths["roll"], band_hz=(0.3, 4.0))
    tc = r.truth[r.models[0].name]
    assert tc.mag_max_db < 3.0 and tc.phase_max_deg < 10.0, (tc.mag_max_db, tc.phase_max_deg)
    # A second run into the same directory refuses instead of overwriting.
    again = subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "campaign", "run", str(SMOKE), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert again.returncode == 5 and "already holds a campaign" in again.stderr
    assert again.stderr.count("\n") == 1


def test_smoke_pilot_path(tmp_path):
    # The sticks fly references only: the smoke manoeuvres as 5° roll-angle references
    # (at 10° the 4 Hz end of the sweep drives the default rate loop's derivative kick
    # into the output limit for a sixth of the time, and the vehicle's mean roll wanders).
    text = SMOKE.read_text().replace('input = "output"', 'input = "angle"')
    mission = parse_mission(text.replace("amplitude = 15", "amplitude = 5"), SMOKE)
    res = _run(mission, tmp_path / "p", path="pilot", speedup=20)
    assert res.status == "complete"
    est = np.load(tmp_path / "p" / "datasets" / "roll_est.npz")
    # No onboard excitation: the sweep arrived through the sticks as the roll reference.
    assert np.max(np.abs(est["exc"])) == 0.0
    assert _band_fraction(est["ref"], float(est["rate_hz"]), 0.2, 4.5) > 0.7
    assert np.ptp(est["angle"]) > np.radians(8)
    flight = res.manifest["flights"][0]
    # The runner holds position with the sticks during and between the manoeuvres.
    assert flight["drift_m"] < 5.0
    # How steadily the sticks were streamed, in vehicle time (50 Hz planned: 20 ms).
    assert all(w["stick_gap_ms"] >= 15.0 for w in flight["windows"])
    chirp = next(d for d in res.manifest["datasets"] if d["manoeuvre"] == "roll_chirp")
    assert chirp["saturated"] < 0.15


def test_interrupted_campaign_resumes(tmp_path):
    out = tmp_path / "r"
    mission = load_mission(SMOKE)
    first = _run(mission, out, stop_after=1)
    assert first.status == "interrupted" and first.manifest["done"] == ["roll_chirp"]
    assert (out / "datasets" / "roll_est.npz").exists()
    with pytest.raises(FileFormatError, match="--resume"):
        _run(mission, out)
    second = _run(mission, out, resume=True)
    assert second.status == "complete"
    assert second.manifest["done"] == ["roll_chirp", "roll_doublet"]
    assert [f["log"] for f in second.manifest["flights"]] == ["flight1.bin", "flight2.bin"]
    assert (out / "datasets" / "roll_val.npz").exists()


def test_resume_downloads_a_log_that_did_not_come_down(tmp_path):
    out = tmp_path / "l"
    mission = load_mission(SMOKE)
    first = _run(mission, out)
    assert first.status == "complete"
    # What a failed download leaves: the flight and its log id, no log, status interrupted.
    man = json.loads((out / "manifest.json").read_text())
    flight = man["flights"][0]
    original = (out / flight["log"]).read_bytes()
    (out / flight["log"]).unlink()
    flight["log"] = None
    man["status"], man["reason"] = "interrupted", "log download failed: (lost)"
    (out / "manifest.json").write_text(json.dumps(man))
    second = _run(mission, out, resume=True)
    assert second.status == "complete" and second.manifest["reason"] == ""
    assert len(second.manifest["flights"]) == 1  # nothing flown again
    assert (out / "flight1.bin").read_bytes() == original
    assert {d["manoeuvre"] for d in second.datasets} == {"roll_chirp", "roll_doublet"}


def test_angle_bound_aborts_and_lands(tmp_path):
    text = SMOKE.read_text().replace(
        "angle_limit_deg = 25", "angle_limit_deg = 25\nabort_angle_deg = 4"
    )
    mission = parse_mission(text, SMOKE)
    out = tmp_path / "a"
    with pytest.raises(CampaignAborted, match="roll .* beyond the 4° bound"):
        _run(mission, out)
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "aborted" and "roll" in man["reason"]
    assert man["flights"][0]["log"]  # landed, disarmed, and the log came down


CUT_MISSION = """
[mission]
name = "cut"
path = "onboard"
rate_hz = 20
altitude_m = 2
settle_s = 1
gap_s = 0.5
seed = 3
[mission.params]
SID_ANG_ERR = 5
LAND_SPEED = 1.0
[[manoeuvre]]
name = "roll_push"
axis = "roll"
input = "output"
signal = "step"
amplitude = 10
duration_s = 8
use = "estimation"
"""


def test_vehicle_cuts_a_manoeuvre_that_loses_the_attitude_and_it_is_flown_again_smaller(
    tmp_path,
):
    # 10 % held on the roll output pushes the roll well away from its zero command: the
    # vehicle's SID_ANG_ERR guard (5° here) ends the excitation; the campaign flies it again
    # at half the amplitude (twice at most) and carries on.
    mission = parse_mission(CUT_MISSION, tmp_path / "cut.toml")
    res = _run(mission, tmp_path / "c", speedup=20)
    assert res.status == "complete"
    events = res.manifest.get("events", [])
    cuts = [e for e in events if "cut short" in e]
    again = [e for e in events if "flown again" in e]
    assert cuts[0].startswith("roll_push: cut short by the vehicle") and "SID_ANG_ERR" in cuts[0]
    assert again[0].startswith("roll_push: flown again at amplitude 5 after it was stopped at 10")
    assert 1 <= len(again) <= 2 and len(cuts) in (len(again), len(again) + 1)
    # one dataset, from the last flight of it: only its window is kept
    (ds,) = res.manifest["datasets"]
    (win,) = res.manifest["flights"][0]["windows"]
    assert win["manoeuvre"] == "roll_push"
    if len(cuts) == len(again):  # the last flight ran its whole length
        assert ds["samples"] >= 8 * 20 * 0.9
    else:
        assert 0 < ds["samples"] < 8 * 20 * 0.9
    assert res.manifest["parameters"]["SID_ANG_ERR"] == 5.0
