"""Parameter covariance against the spread of estimates over noise seeds, and carried on.

A model's reported standard deviations say how far its parameters would move with another
noise record. That can be checked directly: estimate the same known system from many
records that differ only in the noise seed, and compare the spread of the estimates with
the reported standard deviations. The sample standard deviation of R estimates is itself
uncertain by about 1/√(2(R−1)) of it (±10 % for 60 records), so the two must agree within
that, not exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hexagcs.ident.arx import arx
from hexagcs.ident.d2c import d2c_tf
from hexagcs.ident.model import ContinuousModel
from hexagcs.ident.pem import oe
from hexagcs.ident.uncertainty import (
    continuous_covariance,
    frequency_band,
    model_at,
    step_band,
)

TS = 0.02
A = [1.0, -1.5, 0.7]
B = [0.0, 1.0, 0.5]
N = 1500


def _record(seed: int, oe_noise: bool):
    rng = np.random.default_rng(seed)
    u = np.sign(rng.standard_normal(N))  # a random binary input excites every parameter
    e = 0.5 * rng.standard_normal(N)
    if oe_noise:
        y = signal.lfilter(B, A, u) + e
    else:
        y = signal.lfilter(B, A, u) + signal.lfilter([1.0], A, e)
    return u, y


def _spread_vs_reported(fit, runs: int):
    est, rep = [], []
    for seed in range(runs):
        m = fit(*_record(seed, fit is not _arx))
        est.append(m.params)
        rep.append(m.std)
    return np.std(est, axis=0, ddof=1), np.median(rep, axis=0), np.mean(est, axis=0)


def _arx(u, y):
    return arx(u, y, TS, 2, 2, 1)


def _oe(u, y):
    return oe(u, y, TS, 2, 2, 1)


@pytest.mark.parametrize(("fit", "runs"), [(_arx, 200), (_oe, 60)])
def test_reported_std_matches_the_spread_over_seeds(fit, runs):
    spread, reported, mean = _spread_vs_reported(fit, runs)
    tol = 3.0 / np.sqrt(2 * (runs - 1))  # three standard errors of a sample std
    np.testing.assert_allclose(reported / spread, 1.0, atol=tol)
    truth = np.array(A[1:] + B[1:]) if fit is _arx else np.array(B[1:] + A[1:])
    np.testing.assert_allclose(mean, truth, atol=4 * np.max(spread) / np.sqrt(runs) + 1e-3)


def test_continuous_covariance_matches_the_spread_of_d2c():
    runs = 200
    dens, stds = [], []
    for seed in range(runs):
        m = _arx(*_record(seed, False))
        m.continuous = d2c_tf(m.b, m.g_den, m.Ts)
        unc = continuous_covariance(m)
        dens.append(unc.den[1:])
        stds.append(unc.den_std)
    spread = np.std(dens, axis=0, ddof=1)
    tol = 3.0 / np.sqrt(2 * (runs - 1))
    np.testing.assert_allclose(np.median(stds, axis=0) / spread, 1.0, atol=tol)


def test_frequency_and_step_bands_match_the_spread():
    runs = 150
    w = np.array([0.5, 3.0, 12.0])
    t = np.linspace(0.0, 3.0, 31)
    mags, phases, steps, bands = [], [], [], []
    for seed in range(runs):
        m = _arx(*_record(seed, False))
        m.continuous = d2c_tf(m.b, m.g_den, m.Ts)
        g = m.continuous.freqresp(w)
        mags.append(20 * np.log10(np.abs(g)))
        phases.append(np.degrees(np.angle(g)))
        sd_db, sd_deg = frequency_band(m, w)
        y, sd_y = step_band(m, t)
        steps.append(y)
        bands.append(np.concatenate((sd_db, sd_deg, sd_y[5:])))
    reported = np.median(bands, axis=0)
    spread = np.concatenate(
        (np.std(mags, 0, ddof=1), np.std(phases, 0, ddof=1), np.std(steps, 0, ddof=1)[5:])
    )
    tol = 3.0 / np.sqrt(2 * (runs - 1)) + 0.05  # the linearisation adds a few per cent
    np.testing.assert_allclose(reported / spread, 1.0, atol=tol)


def test_model_at_the_estimate_is_the_model():
    m = _arx(*_record(1, False))
    m.continuous = ContinuousModel(*d2c_tf(m.b, m.g_den, m.Ts).__dict__.values())
    g = model_at(m, m.params)
    np.testing.assert_allclose(g.den, m.continuous.den)
    np.testing.assert_allclose(g.num, m.continuous.num)


def test_no_covariance_is_said():
    m = _arx(*_record(2, False))
    m.covariance = None
    with pytest.raises(ValueError, match="no parameter covariance"):
        continuous_covariance(m)
