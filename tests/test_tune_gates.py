"""``hexagcs tune`` holds the gates autotune holds, and chooses the pole when none is given."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from hexagcs.autopilots.loops import controller_for
from hexagcs.cli import main
from hexagcs.tune.analysis import StepMetrics
from hexagcs.tune.gates import gain_gate, step_gate

REAL_LOG = Path(__file__).parent / "data" / "arducopter_4.3.7_quad_auto.bin"
THESIS_ARGS = ["--num", "0.0003662", "8.649", "--den", "1", "4.303", "0.6024"]


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def real_roll_model(tmp_path_factory):
    """The roll model ``hexagcs ident`` makes from the real ArduCopter 4.3.7 log (an ARX
    that fits its validation data to about 10 %)."""
    out = tmp_path_factory.mktemp("ident")
    rc = main(["ident", str(REAL_LOG), "--axis", "roll", "--structure", "arx", "--out", str(out)])
    assert rc == 0
    (path,) = (out / "models").glob("roll_*.json")
    assert json.loads(path.read_text())["fit_sim"] < 50.0
    return path


def test_tune_refuses_gains_from_a_model_that_explains_nothing(real_roll_model, tmp_path, capsys):
    gains = tmp_path / "gains.param"
    argv = ["tune", str(real_roll_model), "--autopilot", "arducopter", "--pole=-3+3j", "--m", "2"]
    rc, out, _ = run(capsys, "--json", *argv)
    assert rc == 0
    res = json.loads(out)
    # the design gives P = 0: the gates say so, with the model's fit
    assert res["params"]["ATC_RAT_RLL_P"] == 0.0
    failed = " ".join(res["gates_failed"])
    assert "fits its validation data to" in failed and "KP = 0" in failed
    assert "ATC_RAT_RLL_P = 0 outside ArduCopter's range" in failed
    assert set(res["gates_failed"]) <= set(res["warnings"])
    rc, out, _ = run(capsys, *argv)
    assert "checks: no warnings" not in out
    assert main([*argv, "--strict", "--gains", str(gains)]) == 4
    assert "design refused (--strict)" in capsys.readouterr().err
    assert not gains.exists()
    # a copy that claims a fit of −500 % is refused the same way, before any design
    bad = tmp_path / "bad.json"
    doc = json.loads(real_roll_model.read_text())
    bad.write_text(json.dumps({**doc, "fit_sim": -500.0}))
    assert main(["tune", str(bad), "--autopilot", "arducopter", "--strict"]) == 4
    assert "-500.0 %" in capsys.readouterr().err


def test_gain_and_step_gates():
    # PX4 with a negative derivative gain: refused by sign
    ctl = controller_for("px4", 0.2, 0.3, -0.01, "roll")
    assert any("MC_ROLLRATE_D" in r for r in gain_gate(0.2, ctl.refusals("roll")))
    assert gain_gate(0.0, []) and not gain_gate(0.2, [])
    assert step_gate(StepMetrics(math.inf, 0.0, math.inf, 1.0))
    assert not step_gate(StepMetrics(0.2, 5.0, 1.0, 1.0))


def test_tune_without_a_pole_chooses_it_as_autotune_does(capsys):
    from hexagcs.tune.checks import OnboardLoop
    from hexagcs.tune.gains import DEFAULT_TF, default_gain
    from hexagcs.tune.pipeline import tune_axis
    from hexagcs.tune.plant import Plant

    rc, out, err = run(capsys, "--json", "tune", *THESIS_ARGS, "--m", "3")
    assert rc == 0, err
    res = json.loads(out)
    assert res["pole_choice"].startswith("pole chosen as autotune does: λ = ")
    loop = OnboardLoop(imax=default_gain("roll", "IMAX"), tf=DEFAULT_TF)
    tu = tune_axis("roll", Plant((0.0003662, 8.649), (1.0, 4.303, 0.6024), 0.0), loop, 3.0)
    assert res["lambda"] == pytest.approx([tu.lam.real, tu.lam.imag])
    assert res["KP"] == pytest.approx(tu.kp)
    rc, out, _ = run(capsys, "tune", *THESIS_ARGS)
    assert rc == 0 and out.startswith("pole chosen as autotune does")


def test_a_pole_pair_typed_by_hand_passes_the_sign_gate_of_the_grid():
    """The campaign screen's and ``retune``'s pole typed by hand: a design whose D comes
    out negative gives no gains (and says which and why); a pole that gives positive gains
    gives them."""
    from hexagcs.tune.checks import OnboardLoop
    from hexagcs.tune.dominant_poles import design
    from hexagcs.tune.gains import DEFAULT_TF, default_gain
    from hexagcs.tune.pipeline import tune_axis
    from hexagcs.tune.plant import Plant

    loop = OnboardLoop(imax=default_gain("roll", "IMAX"), tf=DEFAULT_TF)
    plant = Plant((0.0003662, 8.649), (1.0, 4.303, 0.6024), 0.0)
    slow = complex(-0.5, 2.0)
    assert design(plant, slow, 2.0).kd < 0.0  # the pole placement itself asks for it
    tu = tune_axis("roll", plant, loop, 2.0, lam=slow)
    assert not tu.params
    (warning,) = tu.warnings
    assert "λ = -0.5+2j, m = 2" in warning and "ATC_RAT_RLL_D" in warning
    assert "outside [0," in warning and "not proposed" in warning
    ok = tune_axis("roll", plant, loop, 2.0, lam=complex(-2.0, 4.0))
    assert ok.params["ATC_RAT_RLL_D"] > 0.0 and not ok.warnings
