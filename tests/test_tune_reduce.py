"""Designs on a low-order reduction of the best model instead of a worse model."""

from __future__ import annotations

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


def test_the_reduction_keeps_the_model_over_the_design_band():
    band = design_band(OMEGA_GRID)
    (red, *_) = reductions(FD42, band)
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
