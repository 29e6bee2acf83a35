"""Designs on a low-order reduction of the best model instead of a worse model."""

from __future__ import annotations

import functools
from types import SimpleNamespace

import numpy as np

from hexagcs.autopilots.base import OMEGA_GRID
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.pipeline import tune_axis, tune_from_models
from hexagcs.tune.plant import Plant
from hexagcs.tune.reduce import MAX_ERR_DB, MAX_ERR_DEG, design_band, reductions, response_error

# hexa-sitl's pitch rate as linearised (the simulator's truth on linear_sim), and the two
# models identification fitted to one linear_sim campaign: a frequency-domain fit of
# fourth order close to the truth, and a third-order ARX fitting 18 points worse.
TRUTH = Plant(
    (187.27989167732704, 9.792330965672974, 0.0),
    (1.0, 130.08375542579358, 555.7377801476124, 38.21003953148721, 98.99093740443301, 414.441873066572),
    0.005555555555555556,
)  # fmt: skip
FD42 = Plant(
    (1.4725220272470245, -0.8163560481763891, 0.45862558950240034),
    (1.0, 3.752889376524884, -1.472653511349645, 2.1657469165148298, 4.915593986452144),
    0.012243311215273592,
)
ARX311 = Plant(
    (0.0042597259872430016, 0.8314139163434504, 51.996605839326435),
    (1.0, 29.268993222532337, 158.16456521605417, -262.8683555686987),
    0.0,
)
LOOP = OnboardLoop()


@functools.cache
def _fd42_reductions():
    """fd(4,2)'s reductions over hexa-sitl's design band, fitted once for the tests."""
    return reductions(FD42, design_band(OMEGA_GRID))


def test_the_reduction_keeps_the_model_over_the_design_band():
    band = design_band(OMEGA_GRID)
    (red, *_) = _fd42_reductions()
    w = np.geomspace(*band, 200)
    mag, ph = response_error(red.plant, FD42, w)
    assert mag <= MAX_ERR_DB and ph <= MAX_ERR_DEG
    assert len(red.plant.D) <= 3  # what dominant pole placement can place
    # and it is as near the truth as the model it reduces (0.3-4 Hz, as identification)
    wt = 2 * np.pi * np.geomspace(0.3, 4.0, 200)
    assert response_error(red.plant, TRUTH, wt)[0] < 1.0
    assert response_error(red.plant, TRUTH, wt)[1] < 10.0


def test_a_best_model_without_a_design_is_reduced_not_replaced():
    fd = SimpleNamespace(name="fd(4,2)", fit_sim=97.4, continuous=FD42)
    arx = SimpleNamespace(name="arx(3,1,1)", fit_sim=79.1, continuous=ARX311)
    # the fourth-order model itself has no design the −mα rule accepts
    assert not tune_axis("pitch", FD42, LOOP).params
    tu, used = tune_from_models("pitch", [fd, arx], fd, LOOP)
    assert used is fd and tu.model == "fd(4,2)"
    assert tu.design_model.startswith("fd(4,2) reduced to")
    err = tu.reduction["error_vs_identified"]
    assert err["max_mag_err_db"] <= MAX_ERR_DB and err["max_phase_err_deg"] <= MAX_ERR_DEG
    assert tu.params and tu.warnings[0].startswith("designed on fd(4,2) reduced to")
    # the checks flew the gains on the full model, not on the reduction
    assert tu.plant == FD42.to_dict()
    assert tu.margins["flown_pm_deg"] >= 50.0


def test_the_reduction_holds_the_slow_end_of_the_band_as_the_crossover():
    # Least squares left 5.4° at 2 rad/s (0.3 Hz), where fd(4,2)'s slow unstable pair
    # bends the phase, against 0.7° at the crossover: the design model came 5.6° from the
    # truth over 0.3-4 Hz. Refitted towards the least largest error it stays within the
    # goal over that whole band (1 dB / 5°), the slow end included.
    (red, *_) = _fd42_reductions()
    assert red.order == (2, 0)
    assert red.phase_err_deg < 3.5 and red.mag_err_db < 1.0
    wt = 2 * np.pi * np.geomspace(0.3, 4.0, 200)
    mag, ph = response_error(red.plant, TRUTH, wt)
    assert mag <= 1.0 and ph <= 5.0
    assert response_error(red.plant, TRUTH, wt[:20])[1] <= 5.0  # 0.3-0.4 Hz itself


def test_the_minimax_refit_is_never_worse_than_least_squares(monkeypatch):
    from hexagcs.tune import reduce

    band = design_band(OMEGA_GRID)
    refit = reduce.fit_low_order(FD42, band, 2, 0)
    monkeypatch.setattr(reduce, "MINIMAX_ROUNDS", 0)
    plain = reduce.fit_low_order(FD42, band, 2, 0)
    assert refit.phase_err_deg < plain.phase_err_deg - 1.0
    # the errors reported are those of the plant kept
    w = np.geomspace(*band, reduce.N_FREQ)
    assert response_error(refit.plant, FD42, w) == (refit.mag_err_db, refit.phase_err_deg)


# thesis_sim's pitch (seed 4): the two-pole frequency-domain fit designed on, fitting its
# validation data to 83.0 % (the best, an ARX, 83.7 %), against the same truth.
FD20 = Plant((1.5139198960206455,), (1.0, 4.420164995434244, -1.0563944903338731), 0.012624844626426712)  # fmt: skip


def test_the_design_model_is_judged_over_the_goal_band_whether_reduced_or_not():
    from hexagcs.ident.truth import compare_to_truth
    from hexagcs.tune.design import AxisTune
    from hexagcs.tune.pipeline import design_truth

    used = SimpleNamespace(name="fd(2,0)", continuous=FD20)
    got = design_truth(AxisTune("pitch"), used, TRUTH)
    # within 0.4 dB / 1.3° of the truth over 0.3-4 Hz ...
    assert got["max_mag_err_db"] < 1.0 and got["max_phase_err_deg"] < 2.0
    # ... where identification's own comparison, down to 0.1 Hz (the excitation's band),
    # finds it 8.9 dB / 57° off: every model misses the slow unstable pair there
    ident = compare_to_truth(SimpleNamespace(continuous=FD20), TRUTH, (0.1, 5.0))
    assert ident.mag_max_db > 5.0 and ident.phase_max_deg > 45.0
    # a reduction is judged by its own error against the truth
    tu = AxisTune("pitch", reduction={"error_vs_truth": {"max_mag_err_db": 0.5}})
    assert design_truth(tu, used, TRUTH) == {"max_mag_err_db": 0.5}


# thesis_sim's yaw (seed 4): the frequency-domain fit identification chose, with an
# unstable pole at 0.21 rad/s that the simulator's plant (poles at -0.0085, -4.3, -126)
# does not have, and its reduction, a near integrator behind a lag, as designed on.
YAW_FD31 = Plant((0.054691497423542935, 0.001132271831736973), (1.0, 4.6205670524302, -0.01663282999393764, -0.20748276451839112), 0.01687770952656282)  # fmt: skip
YAW_RED = Plant((33.28671137,), (610.205441, 2813.57953, 1.0), 0.016984483541680032)


def _assert_predicted_on_the_identified_model(tu, profile) -> None:
    """The step of ``tu`` (designed on a reduction) is the identified model's, unflagged."""
    import copy

    from hexagcs.tune.steps import PREDICTED_ON_REDUCTION, predicted_step

    on_full = copy.copy(tu)
    on_full.reduction = {}
    assert predicted_step(tu, profile, dict(tu.params)) == predicted_step(
        on_full, profile, dict(tu.params)
    )
    assert not [w for w in tu.warnings if w.startswith(PREDICTED_ON_REDUCTION)]


def _yaw_on_reduction(full, lam=complex(-1.4, 1.428)):
    from hexagcs.tune.pipeline import tune_axis

    tu = tune_axis("yaw", YAW_RED, LOOP, 3.0, lam=lam, check_plant=full)
    tu.model, tu.reduction = "fd(3,1)", {"plant": YAW_RED.to_dict()}
    return tu


def test_the_step_is_predicted_on_the_reduction_where_slow_poles_outside_its_band_decide():
    import copy

    from hexagcs.autopilots import local_vehicle
    from hexagcs.tune.steps import PREDICTED_ON_REDUCTION, predicted_step

    # The reduction with a slow unstable pole and a slow zero: within 6.3° of it over the
    # band, and at a slow pair a step 11 points wilder at 20°/s, past the 30 % a design
    # may promise (the output's limit lets the pole grow).
    full = Plant(
        tuple(np.polymul(YAW_RED.num, [1.0, 0.02])),
        tuple(np.polymul(YAW_RED.den, [1.0, -0.2])),
        YAW_RED.delay,
    )
    assert response_error(full, YAW_RED, np.geomspace(*design_band(OMEGA_GRID), 200))[1] < 7.0
    profile = local_vehicle()
    tu = _yaw_on_reduction(full, complex(-1.05, 1.071))
    assert tu.params and tu.plant == full.to_dict()
    on_red = copy.copy(tu)
    on_red.plant, on_red.reduction = YAW_RED.to_dict(), {}
    want = predicted_step(on_red, profile, dict(tu.params))
    on_full = copy.copy(tu)
    on_full.reduction = {}
    wild = predicted_step(on_full, profile, dict(tu.params))
    assert wild["overshoot_pct"] > 30.0 > want["overshoot_pct"]
    got = predicted_step(tu, profile, dict(tu.params))
    assert got == want
    assert [w for w in tu.warnings if w.startswith(PREDICTED_ON_REDUCTION)]
    # at the faster pair both steps are calm, 6.6 points apart: the identified model's
    # stands (as on thesis_sim's roll, where the vehicle flew between the two)
    _assert_predicted_on_the_identified_model(_yaw_on_reduction(full), profile)
    # where the identified model and its reduction agree, the identified model predicts
    _assert_predicted_on_the_identified_model(_yaw_on_reduction(YAW_FD31), profile)
