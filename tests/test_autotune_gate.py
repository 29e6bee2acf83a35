"""Gains designed on a model that does not fit its validation data never fly."""

import dataclasses

import numpy as np

from hexagcs.ident import identify
from hexagcs.ident.model import ContinuousModel
from hexagcs.ident.synthetic import ROLL_RATE_TF, exp_chirp, plant_data
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.pipeline import DESIGNED_OS_MAX, MIN_FIT_PCT, tune_from_models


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


def test_a_wild_design_gives_way_to_a_calmer_model():
    # The roll ARX of a smoke campaign whose closed-loop data gave it a spurious unstable
    # pole: its design promised 38 % overshoot, flew 47 %, and the flown doublet fitted
    # the design to 37 %. A model with a lower fit but a calm design is used instead.
    (good,) = _models()
    wild = dataclasses.replace(
        good,
        fit_sim=good.fit_sim + 1.0,
        continuous=ContinuousModel(num=np.array([0.02044, 1.4508, 31.747]),
                                   den=np.array([1.0, 20.716, 97.389, -63.380]),
                                   delay=1 / 60),
    )  # fmt: skip
    alone, _ = tune_from_models("roll", [wild], wild, OnboardLoop())
    assert alone.designed["overshoot_pct"] > DESIGNED_OS_MAX
    assert any("no model gave a calmer design" in w for w in alone.warnings)
    tu, used = tune_from_models("roll", [wild, good], wild, OnboardLoop())
    assert used is good and tu.designed["overshoot_pct"] <= DESIGNED_OS_MAX
