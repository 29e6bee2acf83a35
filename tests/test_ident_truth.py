import control as ct
import numpy as np
import pytest

from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.model import Model
from hexagcs.ident.truth import compare_to_truth

TS = 1 / 60
NUM, DEN = [8.649], [1, 4.303, 0.6024]


def sampled_model(num=NUM, den=DEN, delay=0.0):
    b, f = c2d_zoh(num, den, delay, TS)
    return Model(structure="oe", orders={"nb": 2, "nf": 2, "nk": 1}, Ts=TS, a=[1], b=b, f=f)


def test_exact_model_has_no_error():
    tc = compare_to_truth(sampled_model(), ct.tf(NUM, DEN), (0.1, 5.0))
    assert tc.domain == "continuous"
    assert tc.mag_max_db < 1e-6 and tc.phase_max_deg < 1e-5
    assert tc.f[0] == pytest.approx(0.1) and tc.f[-1] == pytest.approx(5.0)


def test_gain_error_shows_in_magnitude_only():
    tc = compare_to_truth(sampled_model(num=[2 * 8.649]), ct.tf(NUM, DEN), (0.1, 5.0))
    assert tc.mag_max_db == pytest.approx(20 * np.log10(2), rel=1e-6)
    assert tc.mag_rms_db == pytest.approx(20 * np.log10(2), rel=1e-6)
    assert tc.phase_max_deg < 1e-5


def test_missing_delay_shows_in_phase():
    d = 2 * TS
    truth = lambda f: (8.649 / np.polyval(DEN, 2j * np.pi * f)) * np.exp(-2j * np.pi * f * d)  # noqa: E731
    tc = compare_to_truth(sampled_model(), truth, (0.1, 5.0))
    assert tc.mag_max_db < 1e-6
    assert tc.phase_max_deg == pytest.approx(360 * 5.0 * d, rel=1e-6)
    assert np.all(tc.phase_err_deg > 0)  # the model leads the delayed truth


def test_pade_delay_truth_and_discrete_truth():
    n, d = ct.pade(2 * TS, 5)
    truth = ct.tf(NUM, DEN) * ct.tf(n, d)
    tc = compare_to_truth(sampled_model(delay=2 * TS), truth, (0.1, 5.0))
    assert tc.phase_max_deg < 0.01
    gd = ct.sample_system(ct.tf(NUM, DEN), TS, method="zoh")
    td = compare_to_truth(sampled_model(), gd, (0.1, 5.0))
    assert td.domain == "discrete" and td.mag_max_db < 1e-6
