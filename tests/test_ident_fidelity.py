"""Identification as good as the truth allows: the recommended mission (missions/linear_sim.toml)
flown headless with three seeds meets the fidelity goals on every axis, judged against the
simulator's exact hover dynamics over 0.3-4 Hz (roll and pitch 1 dB / 5°, yaw 2 dB / 10°,
validation fits >= 90 %)."""

import json
from pathlib import Path

import pytest

from hexagcs.campaigns.headless import fly_headless
from hexagcs.campaigns.mission import load_mission
from hexagcs.ident.datafiles import read_campaign
from hexagcs.ident.fidelity import GOALS, MIN_FIT_GOAL, score_campaign

MISSION = Path(__file__).parent.parent / "missions" / "linear_sim.toml"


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
