"""The AC_PID model on a loop-rate ArduCopter log, and ``tune --log``: the flown gains beside
the new ones and the model's prediction of what they did."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hexagcs.autopilots.arducopter import controller as ardupilot
from hexagcs.autopilots.loops import controller_for
from hexagcs.cli import main
from hexagcs.logfiles import dataflash
from hexagcs.tune.controllers import simulate_step
from hexagcs.tune.flown import fit_pct, simulate_reference
from hexagcs.tune.plant import Plant

LOG = Path(__file__).parent / "data" / "arducopter_sitl_acro_rollstep.bin"
# P2 process model of that vehicle's roll (RATE.ROut → RATE.R), identified by
# `hexagcs ident LOG --axis roll --resample 100 --cutoff 20` (validation fit 50 %).
P2 = {"num": [12640.0], "den": [1.0, 34.32, 170.4], "delay": 0.00375}


def test_acpid_model_reproduces_the_logged_output():
    log = dataflash.read(LOG, ["RATE", "PIDR", "MODE"])
    mode = log.messages["MODE"]
    t_acro = mode["TimeUS"][list(mode["Mode"]).index(1)]  # entering a mode resets targets
    t_disarm = dataflash.load(LOG, ["ARM"]).armed[-1][1] * 1e6  # disarming resets the PID

    def flying(n):
        keep = (log.messages[n]["TimeUS"] >= t_acro) & (log.messages[n]["TimeUS"] < t_disarm)
        return {k: v[keep] for k, v in log.messages[n].items()}

    rate, pidr = flying("RATE"), flying("PIDR")
    assert np.array_equal(rate["TimeUS"], pidr["TimeUS"])
    gains = ardupilot.gains_from_params(log.params, "roll")
    initial = (pidr["Tar"][0], pidr["Err"][0], pidr["D"][0] / gains.d, pidr["I"][0])
    out = ardupilot.replay_rate_log(
        gains,
        rate["TimeUS"] * 1e-6,
        np.radians(rate["RDes"].astype(float)),
        np.radians(rate["R"].astype(float)),
        limit=pidr["Flags"] & 1,
        initial=initial,
    )
    logged = rate["ROut"][1:].astype(float)
    assert logged.size > 1400 and np.max(np.abs(logged)) > 0.05
    assert np.max(np.abs(out - logged)) < 1e-6
    # Without the one-record shift of the target the model would miss by far:
    pid = ardupilot.ACPID(gains, out_max=math.inf)
    pid.load_state(*initial)
    t = rate["TimeUS"] * 1e-6
    unshifted = [
        pid.update(math.radians(rate["RDes"][k]), math.radians(rate["R"][k]), dt=t[k] - t[k - 1])
        for k in range(1, t.size)
    ]
    assert np.max(np.abs(np.array(unshifted) - logged)) > 1e-3


def test_simulate_reference_is_simulate_step_for_a_step():
    plant = Plant(tuple(P2["num"]), tuple(P2["den"]), P2["delay"])
    ctl = controller_for("arducopter", 0.1, 0.5, 0.002, "roll")
    t_step, y_step, _ = simulate_step(plant, ctl, 0.3, 0.5)
    t = np.arange(-1, 200) * 0.0025  # at rest for one period, then the step at t = 0
    r = np.where(t < 0, 0.0, 0.3)
    y = simulate_reference(plant, controller_for("arducopter", 0.1, 0.5, 0.002, "roll"), t, r)
    assert np.max(np.abs(y_step)) > 0.2
    assert y[1:] == pytest.approx(np.interp(t[1:], t_step, y_step), abs=1e-9)
    assert fit_pct([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) == 100.0
    assert fit_pct([1.0, 2.0, 3.0], [2.0, 2.0, 2.0]) == pytest.approx(0.0)


def test_tune_shows_flown_gains_and_predicts_them(tmp_path, capsys):
    model = tmp_path / "roll.json"
    model.write_text(json.dumps({"axis": "roll", "continuous": P2}))
    argv = ["tune", str(model), "--pole=-15+10j", "--autopilot", "arducopter", "--log", str(LOG)]
    assert main(["--json", *argv, "--window", "32.4:36"]) == 0
    res = json.loads(capsys.readouterr().out)
    lg = res["log"]
    assert lg["file"] == LOG.name and lg["window"][0] == pytest.approx(32.4, abs=0.01)
    assert lg["flown_params"]["ATC_RAT_RLL_P"] == pytest.approx(0.135)
    assert lg["flown_params"]["SCHED_LOOP_RATE"] == 400
    assert lg["prediction_fit_pct"] > 90  # the model explains the vehicle as it flew
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "ATC_RAT_RLL_P 0.135 → " in text and "predicts the logged rate: fit" in text
    for wrong in (["--autopilot", "px4"], ["--autopilot", "hexa-sitl"]):
        assert main([*argv[:3], *wrong, "--log", str(LOG)]) == 2
        assert "log" in capsys.readouterr().err


def test_px4_log_gives_the_flown_k_form_gains(tmp_path, capsys):
    model = tmp_path / "roll.json"
    model.write_text(json.dumps({"axis": "roll", "continuous": P2}))
    ulg = LOG.parent / "px4_sitl_events.ulg"
    argv = ["--json", "tune", str(model), "--pole=-15+10j", "--autopilot", "px4", "--log", str(ulg)]
    assert main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    flown = res["log"]["flown_params"]
    assert (flown["MC_ROLLRATE_K"], flown["MC_ROLLRATE_P"]) == pytest.approx((1.05, 0.15))
    assert res["log"]["prediction_fit_pct"] is not None  # a number, whatever this model's
    assert res["params"]["MC_ROLLRATE_K"] == pytest.approx(res["KP"])
