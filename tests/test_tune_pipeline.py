"""One path from models to gains: the UI's pole choice goes through the gate and fallbacks
autotune uses, and the CLI's design is the pipeline's."""

import dataclasses

import numpy as np
import pytest

from hexagcs.continuous import ContinuousModel
from hexagcs.ident import identify
from hexagcs.ident.synthetic import ROLL_RATE_TF, exp_chirp, plant_data
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.dominant_poles import design
from hexagcs.tune.pipeline import (
    MIN_FIT_PCT,
    AxisTune,
    TuneSource,
    all_gains,
    design_at,
    retune,
    tune_from_models,
    validation_trace,
)

THESIS_POLE = complex(-2, 4)


@pytest.fixture(scope="module")
def roll():
    num, den = ROLL_RATE_TF
    kw = dict(num=num, den=den, noise_std=0.002, axis="roll")
    est = plant_data(exp_chirp(0.1, 5.0, 40.0, 60.0, seed=0), 1 / 60, seed=1, **kw)
    val = plant_data(exp_chirp(0.1, 5.0, 20.0, 60.0, seed=2), 1 / 60, seed=3, **kw)
    r = identify(est, "arx", validation=val, detrend=None)
    return r.models[0], r.val


def test_a_given_pole_is_placed_on_the_best_model(roll):
    model, _ = roll
    tu, used = tune_from_models("roll", [model], model, OnboardLoop(), lam=THESIS_POLE, m=3.0)
    assert used is model and tu.lam == THESIS_POLE and tu.m == 3.0
    d = design(model.continuous, THESIS_POLE, 3.0)
    assert (tu.kp, tu.ki, tu.kd) == pytest.approx((d.kp, d.ki, d.kd), rel=1e-12)
    # The command line's design is the same step of the same pipeline.
    cli = design_at("roll", model.continuous, THESIS_POLE, 3.0, OnboardLoop())
    assert cli.params == tu.params and cli.warnings == tu.warnings


def test_tuning_again_by_hand_keeps_the_minimum_fit_gate(roll):
    model, val = roll
    poor = dataclasses.replace(model, fit_sim=MIN_FIT_PCT - 5.0)
    first = AxisTune("roll", source=TuneSource([poor], poor, val))
    (again,) = retune([first], OnboardLoop(), lam=THESIS_POLE, m=3.0)
    assert again.params == {} and all_gains([again]) == {}
    assert again.warnings[0].startswith("not tuned: no model fits its validation data to 50 %")
    assert again.source is first.source  # kept, to tune again later


def _slow_zero(model):
    """A better-fitting model with a zero at −0.1: a closed-loop pole stays by it, so no KP
    puts the other poles left of −mα (§6.3, the thesis's yaw)."""
    cont = ContinuousModel(np.array([8.6, 0.86]), np.array([1.0, 4.3, 0.6]))
    return dataclasses.replace(
        model, structure="oe", orders={"nb": 2, "nf": 2, "nk": 1}, continuous=cont,
        fit_sim=model.fit_sim + 0.01,
    )  # fmt: skip


def test_a_given_pole_the_best_model_cannot_take_goes_to_the_next_model(roll):
    model, _ = roll
    slow = _slow_zero(model)
    alone, _ = tune_from_models("roll", [slow], slow, OnboardLoop(), lam=THESIS_POLE, m=3.0)
    assert alone.params == {} and alone.lam is None
    assert alone.warnings[0] == "no identified model gave a feasible design"
    assert "m = 1.5: no KP" in alone.warnings[1]  # m was relaxed to the last before giving up
    tu, used = tune_from_models("roll", [slow, model], slow, OnboardLoop(), lam=THESIS_POLE, m=3.0)
    assert used is model and tu.params and tu.lam == THESIS_POLE
    assert tu.warnings[0].startswith(f"designed on {model.name} with m = 3: the best model")


def test_the_validation_plot_shows_the_model_the_gains_were_designed_on(roll):
    model, val = roll
    tu, _ = tune_from_models("roll", [model], model, OnboardLoop(), lam=THESIS_POLE, m=3.0)
    tu.source = TuneSource([model], model, val)
    t, y, ysim = validation_trace(tu)
    assert t[0] == 0.0 and len(t) == len(y) == len(ysim) == len(val.y)
    assert tu.model == model.name and tu.fit == model.fit_sim
    assert np.corrcoef(y, ysim)[0, 1] > 0.95
