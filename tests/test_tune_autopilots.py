"""``hexagcs tune --autopilot arducopter|px4``: gains files that load back, QGroundControl's
parameter file format."""

import json
import math

import numpy as np
import pytest

from hexagcs import paramfile, qgcparams
from hexagcs.cli import main
from hexagcs.errors import FileFormatError

# A hexarotor's roll from normalised rate-controller output to rad/s, with 10 ms of delay.
MODEL = {"axis": "roll", "continuous": {"num": [60.0], "den": [0.03, 1.03, 0.5], "delay": 0.01}}


def tune(tmp_path, capsys, *argv):
    model = tmp_path / "roll.json"
    model.write_text(json.dumps(MODEL))
    rc = main(["--json", "tune", str(model), "--pole=-8+6j", *argv])
    out, err = capsys.readouterr()
    assert rc == 0, err
    return json.loads(out)


def test_arducopter_param_file_loads_back(tmp_path, capsys):
    gains = tmp_path / "roll.param"
    res = tune(tmp_path, capsys, "--autopilot", "arducopter", "--gains", str(gains))
    assert res["autopilot"] == "arducopter" and res["rate_hz"] == 400
    loaded = paramfile.load(gains)
    names = {f"ATC_RAT_RLL_{s}" for s in ("P", "I", "D", "FF", "IMAX", "FLTT", "FLTE", "FLTD")}
    # and the target's acceleration limit from the model: a quarter of its 54 rad/s² per
    # unit of output (2000/((s + 0.49)(s + 33.8)), where its impulse response turns)
    assert set(loaded) == names | {"ATC_ACCEL_R_MAX"}
    p1, p2 = sorted(-np.roots([0.03, 1.03, 0.5]).real)
    t_peak = math.log(p2 / p1) / (p2 - p1)
    peak = 60.0 / 0.03 / (p2 - p1) * (math.exp(-p1 * t_peak) - math.exp(-p2 * t_peak))
    assert loaded["ATC_ACCEL_R_MAX"] == pytest.approx(0.25 * math.degrees(peak) * 100, abs=60)
    assert paramfile.diff(loaded, res["params"]) == []
    # ArduPilot's P, I, D are the parallel gains on the error in rad/s: 1:1 with the design
    assert loaded["ATC_RAT_RLL_P"] == pytest.approx(res["KP"], rel=1e-5)
    assert loaded["ATC_RAT_RLL_D"] == pytest.approx(res["KD"], rel=1e-5)
    assert (loaded["ATC_RAT_RLL_FLTT"], loaded["ATC_RAT_RLL_FLTD"]) == (20.0, 20.0)
    assert "AC_PID at SCHED_LOOP_RATE 400 Hz" in gains.read_text()
    assert res["flown"]["margins"]["pm_deg"] > 40


def test_px4_qgroundcontrol_file_loads_back(tmp_path, capsys):
    gains = tmp_path / "roll.params"
    res = tune(tmp_path, capsys, "--autopilot", "px4", "--gains", str(gains), "--sysid", "3")
    text = gains.read_text()
    lines = text.splitlines()
    assert lines[0] == "# Onboard parameters for Vehicle 3"
    assert "# Stack: PX4" in lines and qgcparams.COLUMNS in lines
    rows = [line.split("\t") for line in lines if not line.startswith("#")]
    assert all(len(r) == 5 and r[0] == "3" and r[1] == "1" and r[4] == "9" for r in rows)
    values = {r.name: r.value for r in qgcparams.loads(text)}
    # the rate gains, and the angle loop's P designed on the loop they close (PX4's angle
    # P goes up with them now that its logged attitude is read to verify it)
    assert set(values) == {f"MC_ROLLRATE_{x}" for x in ("K", "P", "I", "D", "FF")} | {
        "MC_RR_INT_LIM",
        "MC_ROLL_P",
    }
    assert res["angle"]["param"] == "MC_ROLL_P" and res["angle"]["uploaded"]
    assert values["MC_ROLL_P"] == pytest.approx(res["angle"]["p"], rel=1e-6)
    k = values["MC_ROLLRATE_K"]
    assert values["MC_ROLLRATE_P"] == 1.0
    assert k == pytest.approx(res["KP"], rel=1e-6)
    assert k * values["MC_ROLLRATE_I"] == pytest.approx(res["KI"], rel=1e-6)
    assert k * values["MC_ROLLRATE_D"] == pytest.approx(res["KD"], rel=1e-6)


def test_yaw_designs_for_arducopters_error_filter(tmp_path, capsys):
    model = dict(MODEL, axis="yaw")
    (tmp_path / "yaw.json").write_text(json.dumps(model))
    rc = main(["--json", "tune", str(tmp_path / "yaw.json"), "--pole=-3+2j"])
    plain = json.loads(capsys.readouterr().out)
    rc2 = main(["--json", "tune", str(tmp_path / "yaw.json"), "--pole=-3+2j", "--autopilot",
                "arducopter"])  # fmt: skip
    ap = json.loads(capsys.readouterr().out)
    assert rc == rc2 == 0
    assert ap["params"]["ATC_RAT_YAW_FLTE"] == 2.5
    # the 2.5 Hz filter in series is one more closed-loop pole than the plain design
    assert len(ap["poles"]) == len(plain["poles"]) + 1
    assert ap["KP"] != pytest.approx(plain["KP"], rel=1e-3)


def test_qgc_format_round_trip_and_errors(tmp_path):
    path = tmp_path / "p.params"
    qgcparams.save(
        path,
        {"MC_ROLLRATE_K": 0.3, "SYS_AUTOSTART": 4001},
        types={"SYS_AUTOSTART": qgcparams.MAV_PARAM_TYPE_INT32},
        header={"Stack": "PX4"},
    )
    rows = qgcparams.load(path)
    assert rows == [
        qgcparams.Row(1, 1, "MC_ROLLRATE_K", 0.3, 9),
        qgcparams.Row(1, 1, "SYS_AUTOSTART", 4001.0, 6),
    ]
    assert "1\t1\tMC_ROLLRATE_K\t0.3\t9" in path.read_text()
    for bad, reason in (
        ("1\t1\tX\t1\n", "5 tab-separated"),
        ("1\t1\tX\tone\t9\n", "bad value"),
        ("1\t1\tX\t1\t42\n", "MAV_PARAM_TYPE"),
        ("1\t1\tX\t1\t9\n1\t1\tX\t2\t9\n", "twice"),
    ):
        with pytest.raises(FileFormatError, match=reason):
            qgcparams.loads(bad, "f")
    with pytest.raises(ValueError, match="integer"):
        qgcparams.dumps({"N": 1.5}, types={"N": 6})


def test_gains_files_of_either_format_give_their_values(tmp_path):
    """``verify --gains`` takes what ``tune --autopilot px4`` writes and a ``.param`` file."""
    values = {"MC_ROLLRATE_K": 0.3, "MC_ROLLRATE_I": 2.5}
    qgc, param = tmp_path / "g.params", tmp_path / "g.param"
    qgcparams.save(qgc, values, header={"Stack": "PX4"}, comments=["a design"])
    paramfile.save(param, values, comments=["a design"])
    assert qgcparams.load_values(qgc) == values
    assert qgcparams.load_values(param) == values
    qgc.write_text(qgc.read_text() + "MC_ROLLRATE_P 1\n")  # a .param row among QGC's
    with pytest.raises(FileFormatError, match="expected 'NAME VALUE'"):
        qgcparams.load_values(qgc)


def test_autotune_axis_designs_for_arducopter():
    import math

    from hexagcs.tune.autotune import PM_WANTED, tune_axis
    from hexagcs.tune.checks import OnboardLoop

    loop = OnboardLoop(rate_hz=400.0, out_max=1.0, step=math.radians(20))
    model = {"num": [12640.0], "den": [1.0, 34.32, 170.4], "delay": 0.00375}
    r = tune_axis("roll", model, loop, autopilot="arducopter")
    assert set(r.params) == {f"ATC_RAT_RLL_{s}" for s in
                             ("P", "I", "D", "FF", "IMAX", "FLTT", "FLTE", "FLTD")} | {
                             "ATC_ACCEL_R_MAX"}  # fmt: skip
    # the target's acceleration limit from the model (its documented maximum here) and a
    # derivative filter the design may fly: the vehicle's default or twice it
    assert r.params["ATC_ACCEL_R_MAX"] == 180000.0
    assert r.params["ATC_RAT_RLL_FLTD"] in (20.0, 40.0)
    assert r.params["ATC_RAT_RLL_P"] == pytest.approx(r.kp) and r.params["ATC_RAT_RLL_IMAX"] == 0.5
    # faster than hexa-sitl's grid allows, with the margin as AC_PID flies it at 400 Hz
    assert abs(r.lam) > 12.0
    assert r.margins["flown_pm_deg"] >= PM_WANTED
    assert abs(r.flown["overshoot_pct"] - r.designed["overshoot_pct"]) <= 10.0
