"""Parameter recovery of ARX, ARMAX, OE, BJ and process models from synthetic data."""

import numpy as np
import pytest
from scipy import signal

from hexagcs.ident.arx import arx, regressors
from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.errors import IdentError
from hexagcs.ident.pem import armax, bj, oe, stabilize
from hexagcs.ident.process import ProcessType, procest
from hexagcs.ident.synthetic import exp_chirp

A = [1.0, -1.5, 0.7]
B = [0.0, 1.0, 0.5]


def white(n, seed, scale=1.0):
    return scale * np.random.default_rng(seed).standard_normal(n)


def test_regressor_layout_hand_case():
    y = np.arange(1.0, 9.0)
    u = 10 * y
    phi, target, n0 = regressors(y, u, na=2, nb=2, nk=1)
    assert n0 == 2
    # row for t=2: [-y1, -y0, u1, u0]
    assert phi[0].tolist() == [-2, -1, 20, 10]
    assert phi[-1].tolist() == [-7, -6, 70, 60]
    assert target.tolist() == [3, 4, 5, 6, 7, 8]
    phi0, _, n0 = regressors(y, u, na=1, nb=1, nk=0)
    assert n0 == 1 and phi0[0].tolist() == [-1, 20]


def test_arx_recovers_parameters_and_its_covariance_is_honest():
    n, ests, stds = 4000, [], []
    for seed in range(12):
        u = white(n, seed)
        y = signal.lfilter(B, A, u) + signal.lfilter([1.0], A, white(n, 100 + seed, 0.2))
        m = arx(u, y, 0.02, 2, 2, 1)
        ests.append(m.params)
        stds.append(m.std)
    ests, stds = np.array(ests), np.array(stds)
    true = np.array([A[1], A[2], B[1], B[2]])
    assert np.allclose(ests.mean(axis=0), true, atol=3 * stds.mean(axis=0).max())
    # λ(ΦᵀΦ)⁻¹ predicts the spread over noise realisations (within sampling error of 12 runs)
    ratio = ests.std(axis=0, ddof=1) / stds.mean(axis=0)
    assert np.all((ratio > 0.5) & (ratio < 1.6))
    m = arx(white(n, 0), signal.lfilter(B, A, white(n, 0)), 0.02, 2, 2, 1)
    assert m.a.tolist() == pytest.approx(A, abs=1e-9)
    assert m.b.tolist() == pytest.approx(B, abs=1e-9)
    assert m.b[0] == 0.0 and m.orders == {"na": 2, "nb": 2, "nk": 1}


def test_arx_nk_leading_zeros_like_matlab():
    u = white(3000, 1)
    y = signal.lfilter([0, 0, 0, 0.4, 0.2], [1, -0.5], u)
    m = arx(u, y, 0.02, 1, 2, 3)
    assert m.b[:3].tolist() == [0, 0, 0]
    assert m.b[3:] == pytest.approx([0.4, 0.2], abs=1e-9)
    assert m.nk == 3


def test_arx_rejects_no_excitation():
    with pytest.raises(IdentError, match="linearly dependent"):
        arx(np.zeros(500), white(500, 1), 0.02, 2, 2, 1)


def test_armax_recovers_parameters():
    n = 6000
    u, e = white(n, 2), white(n, 3, 0.3)
    c = [1.0, 0.5]
    y = signal.lfilter(B, A, u) + signal.lfilter(c, A, e)
    m = armax(u, y, 0.02, 2, 2, 1, 1)
    true = np.array([A[1], A[2], B[1], B[2], c[1]])
    assert np.all(np.abs(m.params - true) < 4 * m.std)
    assert np.abs(m.params - true).max() < 0.05
    assert m.noise_variance == pytest.approx(0.09, rel=0.1)


def test_oe_recovers_parameters_where_arx_is_biased():
    n = 6000
    f = [1.0, -1.2, 0.5]
    u = white(n, 4)
    y = signal.lfilter(B, f, u) + white(n, 5, 0.5)
    m = oe(u, y, 0.02, 2, 2, 1)
    true = np.array([B[1], B[2], f[1], f[2]])
    assert np.all(np.abs(m.params - true) < 4 * m.std)
    assert m.f == pytest.approx(f, abs=0.02)
    biased = arx(u, y, 0.02, 2, 2, 1)  # white output noise is not ARX noise
    assert np.abs(biased.a[1:] - f[1:]).max() > 5 * np.abs(m.f[1:] - f[1:]).max()


def test_bj_recovers_plant_and_noise_model():
    n = 8000
    f, c, d = [1.0, -1.2, 0.5], [1.0, 0.3], [1.0, -0.8]
    u = white(n, 6)
    y = signal.lfilter(B, f, u) + signal.lfilter(c, d, white(n, 7, 0.2))
    m = bj(u, y, 0.02, 2, 1, 1, 2, 1)
    true = np.array([B[1], B[2], c[1], d[1], f[1], f[2]])
    assert np.all(np.abs(m.params - true) < 4 * m.std)
    assert m.param_names == ["b1", "b2", "c1", "d1", "f1", "f2"]


def test_stabilize_reflects_unstable_roots():
    p = np.poly([2.0, 0.5])
    s = stabilize(p)
    assert sorted(np.abs(np.roots(s))) == pytest.approx([0.5, 0.5])


def test_process_model_recovers_two_poles():
    ts = 1 / 60
    k, tp1, tp2 = 14.36, 6.9, 0.24  # the poles of (5.5)
    u = exp_chirp(0.1, 5.0, 120.0, 60.0, seed=1)
    b, f = c2d_zoh([k], np.convolve([tp1, 1], [tp2, 1]), 0.0, ts)
    y = signal.lfilter(b, f, u) + white(u.size, 2, 0.005)
    m = procest(u, y, ts, "P2")
    assert m.param_names == ["K", "Tp1", "Tp2"]
    assert m.params == pytest.approx([k, tp1, tp2], rel=0.01)
    assert np.all(m.std > 0) and np.all(np.abs(m.params - [k, tp1, tp2]) < 5 * m.std)
    assert m.continuous.den == pytest.approx([1, 1 / tp1 + 1 / tp2, 1 / (tp1 * tp2)], rel=0.01)


def test_process_model_with_fractional_delay():
    ts = 0.02
    k, tp, td = 2.0, 0.3, 0.05  # a delay of 2.5 samples
    u = exp_chirp(0.1, 5.0, 80.0, 50.0, seed=3)
    b, f = c2d_zoh([k], [tp, 1], td, ts)
    y = signal.lfilter(b, f, u) + white(u.size, 4, 0.002)
    m = procest(u, y, ts, "P1D")
    assert m.param_names == ["K", "Tp1", "Td"]
    assert m.params == pytest.approx([k, tp, td], rel=0.01)
    assert np.all(np.abs(m.params - [k, tp, td]) < 5 * m.std)
    assert m.continuous.delay == m.params[2]


def test_process_model_with_zero():
    ts = 0.02
    k, tp1, tp2, tz = 1.5, 1.0, 0.1, 0.4
    u = exp_chirp(0.1, 5.0, 80.0, 50.0, seed=5)
    b, f = c2d_zoh([k * tz, k], np.convolve([tp1, 1], [tp2, 1]), 0.0, ts)
    y = signal.lfilter(b, f, u) + white(u.size, 6, 0.002)
    m = procest(u, y, ts, "P2Z")
    assert m.param_names == ["K", "Tp1", "Tp2", "Tz"]
    assert m.params == pytest.approx([k, tp1, tp2, tz], rel=0.02)


def test_process_type_parsing():
    assert ProcessType.parse("p2dz") == ProcessType(2, True, True)
    assert ProcessType.parse("P3").param_names == ["K", "Tp1", "Tp2", "Tp3"]
    for bad in ("P4", "P2X", "P2DD", "Q1"):
        with pytest.raises(IdentError, match="unknown process model type"):
            ProcessType.parse(bad)


def test_c2d_zoh_fractional_delay_matches_fine_simulation():
    """Sampling a continuous simulation of a held, delayed input gives the same samples."""
    ts, over = 0.05, 200
    num, den, delay = [3.0], [0.4, 1.0], 0.13  # 2.6 samples
    u = white(200, 9)
    b, f = c2d_zoh(num, den, delay, ts)
    y = signal.lfilter(b, f, u)
    # fine grid: input held for Ts and delayed by exactly delay (a multiple of the fine step)
    h = ts / over
    u_fine = np.repeat(u, over)
    lag = int(round(delay / h))
    u_fine = np.concatenate((np.zeros(lag), u_fine))[: u_fine.size]
    bf, ff = c2d_zoh(num, den, 0.0, h)
    y_fine = signal.lfilter(bf, ff, u_fine)
    assert np.max(np.abs(y_fine[::over] - y)) < 1e-9
