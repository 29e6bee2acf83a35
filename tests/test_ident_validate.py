import numpy as np
import pytest
from scipy import signal

from hexagcs.ident.arx import arx
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import Model
from hexagcs.ident.validate import (
    Z99,
    compare,
    covariance,
    cross_bound,
    fit_percent,
    predict,
    residual_analysis,
    residual_tests,
    residuals,
)


def test_fit_percent_hand_case():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    yhat = np.array([1.0, 2.0, 3.0, 5.0])
    # ‖y − ŷ‖ = 1, ‖y − ȳ‖ = √(2.25 + 0.25 + 0.25 + 2.25) = √5
    assert fit_percent(y, yhat) == pytest.approx(100 * (1 - 1 / np.sqrt(5)))
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 2.5)) == pytest.approx(0.0)
    assert fit_percent(y, np.array([1.0, 2, 3, np.inf])) == -np.inf
    with pytest.raises(IdentError):
        fit_percent(np.ones(4), yhat)


def _armax_model():
    return Model(
        structure="armax", orders={"na": 2, "nb": 2, "nc": 1, "nk": 1}, Ts=0.1,
        a=[1.0, -1.2, 0.5], b=[0.0, 1.0, 0.4], c=[1.0, 0.6],
    )  # fmt: skip


def _k_step_by_iteration(m, u, y, k):
    """ŷ(t|t−k) by running the one-step predictor forwards with its own predictions.

    For ARMAX, ŷ(t|t−1) = −a1 y(t−1) − a2 y(t−2) + b·u + c1 e(t−1); beyond the data up to
    t−k, unknown outputs are replaced by their predictions and unknown innovations by 0.
    """
    n = y.size
    e = residuals(m, u, y, initial="zero")
    out = np.zeros(n)
    a, b, c = m.a, m.b, m.c
    for t in range(n):
        known = t - k  # data up to and including this index is known
        yy = {}
        for s in range(max(known + 1, 0), t + 1):
            acc = sum(b[j] * u[s - j] for j in range(len(b)) if s - j >= 0)
            for i in range(1, len(a)):
                if s - i >= 0:
                    acc -= a[i] * (y[s - i] if s - i <= known else yy[s - i])
            for i in range(1, len(c)):
                if 0 <= s - i <= known:
                    acc += c[i] * e[s - i]
            yy[s] = acc
        out[t] = yy[t]
    return out


@pytest.mark.parametrize("k", [1, 2, 5])
def test_k_step_prediction_matches_direct_iteration(k):
    rng = np.random.default_rng(0)
    m = _armax_model()
    u = rng.standard_normal(120)
    y = signal.lfilter(m.b, m.a, u) + signal.lfilter(m.c, m.a, 0.3 * rng.standard_normal(120))
    fast = predict(m, u, y, k=k, initial="zero")
    slow = _k_step_by_iteration(m, u, y, k)
    assert np.max(np.abs(fast - slow)) < 1e-9


def test_long_horizon_prediction_is_simulation():
    rng = np.random.default_rng(1)
    m = _armax_model()
    u = rng.standard_normal(300)
    y = signal.lfilter(m.b, m.a, u) + 0.1 * rng.standard_normal(300)
    sim = signal.lfilter(m.b, m.a, u)
    assert np.max(np.abs(predict(m, u, y, k=None, initial="zero") - sim)) < 1e-12
    assert np.max(np.abs(predict(m, u, y, k=300, initial="zero") - sim)) < 1e-9


def test_estimated_initial_state_removes_a_start_transient():
    rng = np.random.default_rng(2)
    b, a = [0.0, 0.05], [1.0, -0.95]
    u = rng.standard_normal(400)
    y_full = signal.lfilter(b, a, np.concatenate((np.ones(200), u)))
    y = y_full[200:]  # the record starts while the system is far from rest
    m = Model(structure="oe", orders={"nb": 1, "nf": 1, "nk": 1}, Ts=0.1, a=[1], b=b, f=a)
    fit_zero, _ = compare(m, u, y, initial="zero")
    fit_est, _ = compare(m, u, y)
    assert fit_est > 99.999
    assert fit_zero < 99.0


def test_covariance_is_the_biased_sample_estimate():
    x = np.array([1.0, 2.0, -1.0])
    z = np.array([0.5, -1.0, 2.0])
    r = covariance(x, z, np.array([-1, 0, 1, 2]))
    # R_xz(τ) = (1/N) Σ_t x(t+τ) z(t)
    assert r[1] == pytest.approx((0.5 - 2.0 - 2.0) / 3)
    assert r[2] == pytest.approx((2.0 * 0.5 + -1.0 * -1.0) / 3)
    assert r[3] == pytest.approx((-1.0 * 0.5) / 3)
    assert r[0] == pytest.approx((1.0 * -1.0 + 2.0 * 2.0) / 3)


def test_cross_bound_hand_case():
    eps = np.array([1.0, -1.0, 2.0, 0.0])
    u = np.array([0.5, 1.0, -0.5, 1.0])
    n = 4
    # R_ε(k) and R_u(k) for k = 0, 1 by hand (both even in k)
    re0 = (1 + 1 + 4 + 0) / n
    re1 = (-1 * 1 + 2 * -1 + 0 * 2) / n
    ru0 = (0.25 + 1 + 0.25 + 1) / n
    ru1 = (1 * 0.5 + -0.5 * 1 + 1 * -0.5) / n
    pr = (re0 * ru0 + 2 * re1 * ru1) / n  # (B.3) truncated at M = 1
    assert cross_bound(eps, u, 1) == pytest.approx(3 * np.sqrt(pr))
    assert cross_bound(eps, u, 0) == pytest.approx(3 * np.sqrt(re0 * ru0 / n))


def test_residual_tests_pass_for_true_model_and_fail_for_missing_dynamics():
    rng = np.random.default_rng(3)
    n = 4000
    a, b = [1.0, -1.5, 0.7], [0.0, 1.0, 0.5]
    u = rng.standard_normal(n)
    y = signal.lfilter(b, a, u) + signal.lfilter([1.0], a, 0.1 * rng.standard_normal(n))
    good = arx(u, y, 0.02, 2, 2, 1)
    ra = residual_analysis(good, u, y, max_lag=20)
    assert ra.white and ra.independent
    assert ra.r_ee_bound == pytest.approx(Z99 / np.sqrt(n))
    assert ra.r_ee[ra.lags == 0][0] == pytest.approx(1.0)
    poor = arx(u, y, 0.02, 1, 1, 1)
    rp = residual_analysis(poor, u, y, max_lag=20)
    assert not rp.independent
    assert not rp.white


def test_feedback_shows_only_at_negative_lags():
    rng = np.random.default_rng(4)
    n = 5000
    eps = rng.standard_normal(n)
    u = np.concatenate(([0.0, 0.0], eps[:-2])) + 0.5 * rng.standard_normal(n)  # u follows ε
    ra = residual_tests(eps, u, max_lag=10)
    assert ra.independent  # τ ≥ 0 is clean
    assert not ra.independent_all_lags  # R_εu(−2) is large
    assert np.argmax(np.abs(ra.r_eu)) == np.flatnonzero(ra.lags == -2)[0]
