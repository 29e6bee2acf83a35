"""One continuous model type: what identification returns is what tuning designs for."""

import json

import numpy as np
import pytest

from hexagcs.continuous import ContinuousModel, as_continuous
from hexagcs.errors import FileFormatError, UsageError
from hexagcs.ident import identify
from hexagcs.ident.modelfile import save_model
from hexagcs.ident.synthetic import ROLL_RATE_TF, exp_chirp, plant_data
from hexagcs.tune.dominant_poles import design
from hexagcs.tune.plant import Plant, load_model

TS = 1 / 60


@pytest.fixture(scope="module")
def identified():
    est = plant_data(exp_chirp(0.1, 5, 40, 60, seed=0), TS, noise_std=0.002, seed=1, axis="roll")
    val = plant_data(exp_chirp(0.1, 5, 20, 60, seed=2), TS, noise_std=0.002, seed=3, axis="roll")
    return identify(est, "arx", [2, 2, 1], validation=val, detrend=None).best


def test_tuning_designs_on_the_identified_model_itself(identified, tmp_path):
    cont = identified.continuous
    assert Plant is ContinuousModel and isinstance(cont, Plant)
    lam = complex(-2.1, 2.14)
    d = design(cont, lam, 3.0)
    # the same design as from the model file the tuning command reads
    plant, axis = load_model(save_model(tmp_path / "roll.json", identified))
    assert axis == "roll" and plant == cont
    d_file = design(plant, lam, 3.0)
    assert (d.kp, d.ki, d.kd) == (d_file.kp, d_file.ki, d_file.kd)
    # and as the thesis's (5.5) within the identification's error
    thesis = design(Plant(*ROLL_RATE_TF), lam, 3.0)
    assert d.kp == pytest.approx(thesis.kp, rel=0.05)


def test_dict_conversions_round_trip_and_refuse_bad_models():
    g = ContinuousModel([0.0, 2.0, 1.0], [1.0, 3.0, 2.0], 0.02)
    assert g.num.tolist() == [2.0, 1.0]  # leading zeros dropped: honest degrees
    doc = json.loads(json.dumps(g.to_dict()))
    assert doc == {"num": [2.0, 1.0], "den": [1.0, 3.0, 2.0], "delay": 0.02}
    assert ContinuousModel.from_dict(doc) == g and as_continuous(doc) == g
    assert as_continuous(g) is g
    assert ContinuousModel.from_dict({"num": [1], "den": [1, 1], "delay": None}).delay == 0.0
    w = np.array([0.5, 3.0])
    assert g.freqresp(w) == pytest.approx(g(1j * w))
    with pytest.raises(UsageError, match="proper"):
        ContinuousModel([1.0, 0.0, 0.0], [1.0, 1.0])
    with pytest.raises(FileFormatError, match="x.json needs numeric"):
        ContinuousModel.from_dict({"num": ["a"], "den": [1]}, "x.json")
    with pytest.raises(FileFormatError, match="delay must be"):
        ContinuousModel.from_dict({"num": [1], "den": [1, 1], "delay": -1})
    with pytest.raises(ValueError):
        g.num[0] = 5.0  # read-only: a model shared by identification and tuning stays put
