"""``hexagcs tune --log FLIGHT.ulg`` without a model: the axis identified from the ULog and
designed for PX4's RateControl, through autotune's gates, on PX4 logs of tests/data."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hexagcs import qgcparams
from hexagcs.cli import main
from hexagcs.errors import EXIT_FILE, EXIT_REFUSED, EXIT_USAGE
from hexagcs.tune.pipeline import MIN_FIT_PCT

DATA = Path(__file__).parent / "data"
#: A hexagcs campaign on PX4's SITL (SIH quad, SDLOG_PROFILE 24), cut to its roll chirp and
#: doublet: the torque set-point and the angular velocity at the 250 Hz loop rate.
CAMPAIGN = DATA / "px4_sitl_campaign_roll.ulg"
#: PX4's SITL flying take-off to RTL, nothing excited: the rate barely moves.
EVENTS = DATA / "px4_sitl_events.ulg"
#: A real CubeOrange VTOL, 1.1 s in the air.
CUBE = DATA / "px4_cubeorange_vtol.ulg"


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_a_campaign_ulog_gives_px4_gains_with_the_pole_chosen_as_autotune_does(tmp_path, capsys):
    gains = tmp_path / "roll.params"
    rc, out, err = run(capsys, "--json", "tune", "--log", str(CAMPAIGN), "--axis", "roll",
                       "--gains", str(gains), "--out", str(tmp_path / "out"))  # fmt: skip
    assert rc == 0, err
    doc = json.loads(out)
    (roll,) = doc["axes"]
    # Identified from the log's torque set-point and rate, well enough for autotune.
    ident = roll["identified"]
    assert ident["input"] == "vehicle_torque_setpoint.xyz[0]", ident
    assert ident["output"] == "vehicle_angular_velocity.xyz[0]", ident
    assert ident["model"]["fit_sim"] >= MIN_FIT_PCT, ident
    # Designed for PX4's loop at the rate the log holds the torque at (not IMU_GYRO_RATEMAX's
    # 800 Hz), with the pole pair chosen from autotune's grid, and through every gate.
    assert roll["autopilot"] == "px4" and roll["rate_hz"] == 250.0, roll["rate_hz"]
    assert roll["pole_choice"].startswith("pole chosen as autotune does"), roll["pole_choice"]
    assert roll["gates_failed"] == []
    p = roll["params"]
    assert {"MC_ROLLRATE_K", "MC_ROLLRATE_P", "MC_ROLLRATE_I", "MC_ROLLRATE_D"} <= set(p)
    assert p["MC_ROLLRATE_P"] == 1.0 and p["MC_ROLLRATE_K"] == pytest.approx(roll["KP"])
    assert p["MC_ROLLRATE_I"] == pytest.approx(roll["KI"] / roll["KP"])
    assert p["MC_ROLLRATE_D"] == pytest.approx(roll["KD"] / roll["KP"])
    assert roll["KP"] > 0 and roll["KI"] > 0 and roll["KD"] > 0
    assert 0.0 < roll["flown"]["step"]["rise_s"] < 0.5
    # The gains the log flew (PX4's defaults) beside the new ones, and the model's
    # prediction of what they did.
    assert roll["log"]["flown_params"]["MC_ROLLRATE_P"] == pytest.approx(0.15)
    assert roll["log"]["prediction_fit_pct"] > 0
    # QGroundControl's file with PX4's names, and the model designed on.
    assert qgcparams.load_values(gains) == pytest.approx(p)
    assert (tmp_path / "out" / "models" / "roll.json").is_file()
    assert (tmp_path / "out" / "tune_roll.json").is_file()


def test_a_ulog_of_a_flight_without_excitation_is_refused_by_the_fit_gate(tmp_path, capsys):
    gains = tmp_path / "g.params"
    argv = ["tune", "--log", str(EVENTS), "--axis", "roll", "--gains", str(gains)]
    rc, _, err = run(capsys, *argv, "--strict")
    assert rc == EXIT_REFUSED and len(err.strip().splitlines()) == 1, err
    assert "roll: the model fits its validation data to" in err and "--strict" in err, err
    assert not gains.exists()


def test_logs_that_cannot_be_tuned_say_why_in_one_line(capsys):
    rc, _, err = run(capsys, "tune", "--log", str(CUBE), "--axis", "roll")
    assert rc == EXIT_FILE and "no airborne data for roll" in err, err
    assert len(err.strip().splitlines()) == 1
    rc, _, err = run(capsys, "tune", "--log", str(CAMPAIGN), "--autopilot", "arducopter")
    assert rc == EXIT_USAGE and "--autopilot px4" in err, err
    rc, _, err = run(capsys, "tune", "--log", str(CAMPAIGN), "--kp", "0.1", "--pole=-9+9j")
    assert rc == EXIT_USAGE and "--axis" in err, err


def test_every_axis_of_a_log_is_tuned_that_can_be_and_the_others_say_why(capsys):
    """Without --axis every axis of the log: on the roll campaign's log the pitch model
    takes no design at the pole pair given, roll and yaw do; their gains are written, and
    pitch is said not tuned, with the reason."""
    rc, out, err = run(capsys, "--json", "tune", "--log", str(CAMPAIGN), "--pole=-12+9j")
    assert rc == 0, err
    doc = json.loads(out)
    assert [a["axis"] for a in doc["axes"]] == ["roll", "yaw"]
    assert "MC_YAWRATE_K" in doc["axes"][1]["params"]
    assert any(w.startswith("pitch: not tuned (no KP in") for w in doc["warnings"]), doc
