"""Gains designed on a model that does not fit its validation data never fly."""

import dataclasses

from hexagcs.ident import identify
from hexagcs.ident.synthetic import ROLL_RATE_TF, exp_chirp, plant_data
from hexagcs.tune.autotune import MIN_FIT_PCT, tune_from_models
from hexagcs.tune.checks import OnboardLoop


def _models():
    num, den = ROLL_RATE_TF
    kw = dict(num=num, den=den, noise_std=0.002, axis="roll")
    est = plant_data(exp_chirp(0.1, 5.0, 40.0, 60.0, seed=0), 1 / 60, seed=1, **kw)
    val = plant_data(exp_chirp(0.1, 5.0, 20.0, 60.0, seed=2), 1 / 60, seed=3, **kw)
    return identify(est, "arx", validation=val, detrend=None).models


def test_a_well_fitting_model_is_tuned():
    (model,) = _models()
    assert model.fit_sim > 90.0
    tu, used = tune_from_models("roll", [model], model, OnboardLoop())
    assert tu.params and used is model


def test_a_poorly_fitting_model_leaves_the_gains_alone():
    (model,) = _models()
    poor = dataclasses.replace(model, fit_sim=MIN_FIT_PCT - 10.0)
    tu, _ = tune_from_models("roll", [poor], poor, OnboardLoop())
    assert tu.params == {} and tu.kp == 0.0
    (warning,) = tu.warnings
    assert warning.startswith("not tuned: no model fits its validation data to 50 % (best 40 %)")
