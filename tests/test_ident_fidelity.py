"""Identification as good as the truth allows: the recommended mission (missions/linear_sim.toml)
flown headless with three seeds meets the fidelity goals on every axis, judged against the
simulator's exact hover dynamics over 0.3-4 Hz (roll and pitch 1 dB / 5°, yaw 2 dB / 10°,
validation fits >= 90 %); the thesis's campaign (missions/thesis_sim.toml), a fifth of it at
the controller's limit, 2 dB / 10° on every axis."""

import json
from pathlib import Path

import pytest

from hexagcs.campaigns.headless import fly_headless
from hexagcs.campaigns.mission import load_mission
from hexagcs.ident.datafiles import read_campaign
from hexagcs.ident.fidelity import GOALS, MIN_FIT_GOAL, mission_goals, score_campaign

MISSION = Path(__file__).parent.parent / "missions" / "linear_sim.toml"
THESIS = Path(__file__).parent.parent / "missions" / "thesis_sim.toml"


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_recommended_mission_meets_the_goals_on_every_axis(tmp_path, seed):
    camp = fly_headless(load_mission(MISSION), tmp_path / "c", seed=seed)
    # flown on hexa-sitl the vehicle would not have cut a manoeuvre short (SID_ANG_ERR)
    assert json.loads((camp / "manifest.json").read_text())["events"] == []
    scores = score_campaign(camp)
    assert set(scores) == set(GOALS)
    for axis, sc in scores.items():
        mag, ph = GOALS[axis]
        assert sc.mag_db <= mag and sc.phase_deg <= ph, (axis, sc)
        assert sc.fit >= MIN_FIT_GOAL, (axis, sc)
        assert sc.reason.startswith(sc.model)


def test_thesis_campaign_meets_its_goals_on_every_axis(tmp_path):
    # seed 3: a direct ARX fit of the logged yaw output validated best and was 3.6 dB off the
    # truth at 4 Hz
    camp = fly_headless(load_mission(THESIS), tmp_path / "c", seed=3)
    manifest = json.loads((camp / "manifest.json").read_text())
    chirps = [d for d in manifest["datasets"] if d["use"] == "estimation"]
    assert all(d["motors_at_limit"] > 0.05 for d in chirps)
    goals, min_fit = mission_goals("thesis_sim")
    assert min_fit is None
    for axis, sc in score_campaign(camp).items():
        assert sc.meets(axis, goals, min_fit), (axis, sc)
        assert "input: " in sc.reason


def test_headless_campaign_reads_as_a_flown_one(tmp_path):
    camp = fly_headless(load_mission(MISSION), tmp_path / "c", seed=1)
    manifest = json.loads((camp / "manifest.json").read_text())
    assert manifest["autopilot"]["profile"] == "hexa_sitl" and manifest["parameters"]["SID_POSHOLD"]
    sets, truths = read_campaign(camp)
    est, val = sets["yaw"]
    assert est.r is not None and est.filter_hz == 6.0 and est.fs == pytest.approx(60.0)
    # the yaw loop is known; roll and pitch flew with the position hold, which it lacks
    assert est.loop is not None and "rate PID 60/0/120" in est.loop.description
    assert sets["roll"][0].loop is None
    assert set(truths) == {"roll", "pitch", "yaw"}
