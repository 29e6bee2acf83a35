"""The autopilots' digital filters against scipy.signal's designs and a sample-by-sample
reference of ArduPilot's direct form I notch, on synthetic data."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hexagcs.filters import digital

FS = 2000.0


def _sine(f, n=8000, fs=FS):
    t = np.arange(n) / fs
    return np.sin(2 * np.pi * f * t)


@pytest.mark.parametrize("fc", [5.0, 20.0, 80.0, 400.0, 900.0])
def test_lowpass2p_is_scipy_butterworth(fc):
    b, a = digital.lowpass2p(fc, FS)
    bs, as_ = signal.butter(2, fc, fs=FS)
    np.testing.assert_allclose(b, bs, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a, as_, rtol=1e-9, atol=1e-12)
    # -3 dB at the cutoff
    assert digital.gain_db([(b, a)], [fc], FS)[0] == pytest.approx(-3.0103, abs=1e-3)


def test_lowpass2p_off_outside_its_range():
    for fc in (0.0, -1.0, FS / 2, FS):
        assert digital.gain_db([digital.lowpass2p(fc, FS)], [10.0, 500.0], FS) == pytest.approx(0.0)


def test_lowpass1_is_the_exponential_smoother():
    fc, fs = 12.0, 400.0
    x = np.random.default_rng(1).normal(size=500)
    y, _ = digital.apply([digital.lowpass1(fc, fs)], x, zi=[np.zeros(2)])
    alpha = (1 / fs) / (1 / fs + 1 / (2 * np.pi * fc))
    ref = np.empty_like(x)
    acc = 0.0
    for i, v in enumerate(x):  # AC_PID: output += (sample - output) * alpha
        acc += (v - acc) * alpha
        ref[i] = acc
    np.testing.assert_allclose(y, ref, rtol=1e-12, atol=1e-12)


def test_ardupilot_notch_depth_and_width():
    fc, bw, att = 110.0, 40.0, 40.0
    sec = digital.notch(fc, bw, att, FS)
    assert digital.gain_db([sec], [fc], FS)[0] == pytest.approx(-att, abs=1e-6)
    # far from the centre it passes
    assert abs(digital.gain_db([sec], [5.0], FS)[0]) < 0.05
    # a sine at the centre comes out att dB smaller once the transient is over
    y, _ = digital.apply([sec], _sine(fc))
    ratio = np.std(y[4000:]) / np.std(_sine(fc)[4000:])
    assert 20 * np.log10(ratio) == pytest.approx(-att, abs=0.5)


def test_ardupilot_notch_of_infinite_depth_is_scipy_iirnotch():
    # With A -> 0 ArduPilot's notch is the RBJ notch scipy's iirnotch designs for the same Q.
    fc, bw = 110.0, 40.0
    _, q = digital.notch_a_q(fc, bw, 40.0)
    b, a = digital.notch_aq(fc, FS, 0.0, q)
    # ArduPilot's alpha is sin(w0)/2Q, iirnotch's tan(w0/2Q'): the same filter for this Q'
    w0 = 2 * np.pi * fc / FS
    q_scipy = w0 / (2 * np.arctan(np.sin(w0) / (2 * q)))
    bs, as_ = signal.iirnotch(fc, q_scipy, fs=FS)
    np.testing.assert_allclose(b, bs, rtol=1e-9)
    np.testing.assert_allclose(a, as_, rtol=1e-9)
    f = np.linspace(1, 990, 500)
    h = digital.response([(b, a)], f, FS)
    hs = signal.freqz(bs, as_, worN=f, fs=FS)[1]
    np.testing.assert_allclose(np.abs(h), np.abs(hs), atol=1e-9)


def test_px4_notch_is_scipy_iirnotch():
    fc, bw = 150.0, 30.0
    b, a = digital.notch_px4(fc, bw, FS)
    f = np.linspace(1, 990, 500)
    h = digital.response([(b, a)], f, FS)
    # PX4 places the -3 dB points bw apart after warping: iirnotch with Q = fc/bw is close,
    # and both null the centre exactly
    bs, as_ = signal.iirnotch(fc, fc / bw, fs=FS)
    hs = signal.freqz(bs, as_, worN=f, fs=FS)[1]
    np.testing.assert_allclose(np.abs(h), np.abs(hs), atol=0.02)
    assert abs(digital.response([(b, a)], [fc], FS)[0]) < 1e-9
    assert digital.gain_db([digital.notch_px4(0.0, bw, FS)], [fc], FS)[0] == pytest.approx(0.0)


def test_harmonic_centres_and_limits():
    assert digital.harmonic_numbers(3) == [1, 2]
    assert digital.harmonic_numbers(0b101) == [1, 3]
    assert digital.harmonic_centres(110.0, 7, FS) == [110.0, 220.0, 330.0]
    # harmonics at or above 0.48 fs are left out; the fundamental is held below it
    assert digital.harmonic_centres(400.0, 7, 1000.0) == [400.0]
    assert digital.harmonic_centres(600.0, 1, 1000.0) == []
    a, q, spread = digital.harmonic_a_q(100.0, 50.0, 40.0, FS, double=True)
    cs = digital.harmonic_centres(100.0, 1, FS, double=True, spread=spread)
    assert cs == pytest.approx([100 * (1 - 50 / 3200), 100 * (1 + 50 / 3200)])


def test_throttle_centre_is_clamped_like_ardupilot():
    f = digital.throttle_centre(110.0, 0.2, np.array([0.0, 0.1, 0.2, 0.45, -0.1]))
    np.testing.assert_allclose(f, [110.0, 110.0, 110.0, 110.0 * 1.5, 110.0])
    f = digital.throttle_centre(110.0, 0.2, np.array([0.05, 0.8]), min_ratio=0.6)
    np.testing.assert_allclose(f, [66.0, 220.0])
    assert digital.throttle_centre(110.0, 0.0, 0.9) == pytest.approx(110.0)


def _reference_harmonic_notch(x, fs, fund, bw, att, harmonics, update_hz):
    """ArduPilot's HarmonicNotchFilter written out sample by sample (direct form I)."""
    a_, q = digital.notch_a_q(fund[0], bw, att)
    step = int(round(fs / update_hz))
    orders = digital.harmonic_numbers(harmonics)
    hist = [dict(x1=x[0], x2=x[0], y1=x[0], y2=x[0], c=None) for _ in orders]
    coeffs = [None] * len(orders)
    out = np.empty_like(x)
    for i, v in enumerate(x):
        if i % step == 0:
            for k, n in enumerate(orders):
                c = min(max(fund[i], 1.0), 0.48 * fs) * n
                prev = hist[k]["c"]
                if prev is not None:
                    c = min(max(c, prev * 0.95), prev / 0.95)
                hist[k]["c"] = c
                w = 2 * np.pi * c / fs
                al = np.sin(w) / (2 * q)
                coeffs[k] = (np.array([1 + al * a_**2, -2 * np.cos(w), 1 - al * a_**2]) / (1 + al),
                             np.array([1 + al, -2 * np.cos(w), 1 - al]) / (1 + al))  # fmt: skip
        s = v
        for k in range(len(orders)):
            b, a = coeffs[k]
            h = hist[k]
            o = b[0] * s + b[1] * h["x1"] + b[2] * h["x2"] - a[1] * h["y1"] - a[2] * h["y2"]
            h["x2"], h["x1"], h["y2"], h["y1"] = h["x1"], s, h["y1"], o
            s = o
        out[i] = s
    return out


def test_harmonic_notch_follows_a_moving_centre_like_ardupilot():
    rng = np.random.default_rng(7)
    n = 3000
    fund = np.linspace(100.0, 160.0, n)  # a throttle ramp: the fundamental moves 60 Hz
    x = rng.normal(size=n)
    y = digital.harmonic_notch_apply(x, FS, fund, 40.0, 40.0, 3, update_hz=200.0)
    ref = _reference_harmonic_notch(x, FS, fund, 40.0, 40.0, 3, 200.0)
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-9)


def test_harmonic_notch_slews_a_step_at_5_percent_per_update():
    n = 2000
    fund = np.where(np.arange(n) < 400, 100.0, 200.0)
    x = np.random.default_rng(3).normal(size=n)
    y = digital.harmonic_notch_apply(x, FS, fund, 40.0, 40.0, 1, update_hz=200.0)
    ref = _reference_harmonic_notch(x, FS, fund, 40.0, 40.0, 1, 200.0)
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-9)
    assert digital.slew_limited(np.array([100.0, 200.0, 200.0]))[1] == pytest.approx(100 / 0.95)


def test_harmonic_notch_removes_a_tone_that_moves_with_it():
    n = 20000
    t = np.arange(n) / FS
    fund = 100.0 + 30.0 * t / t[-1]
    phase = 2 * np.pi * np.cumsum(fund) / FS
    x = np.sin(phase) + 0.5 * np.sin(2 * phase)
    y = digital.harmonic_notch_apply(x, FS, fund, 40.0, 40.0, 3)
    assert 20 * np.log10(np.std(y[2000:]) / np.std(x[2000:])) < -25.0


def test_phase_of_a_lowpass_is_scipy_freqz_phase():
    sec = digital.lowpass2p(20.0, FS)
    f = np.array([1.0, 5.0, 20.0, 60.0])
    w, h = signal.freqz(*signal.butter(2, 20.0, fs=FS), worN=f, fs=FS)
    np.testing.assert_allclose(
        digital.phase_deg([sec], f, FS), np.degrees(np.unwrap(np.angle(h))), atol=1e-6
    )
    assert digital.phase_deg([sec], [20.0], FS)[0] == pytest.approx(-90.0, abs=0.5)


def test_notch_rows_are_the_single_notch():
    """The vectorised coefficients the moving notch runs on are :func:`notch_aq`'s, pass-
    throughs included (NaN, 0 and beyond Nyquist)."""
    a, q = digital.notch_a_q(80.0, 40.0, 40.0)
    centres = np.array([80.0, 35.5, np.nan, 0.0, 0.6 * FS, 0.3 * FS])
    b, den = digital.notch_aq_many(centres, FS, a, q)
    for c, bb, dd in zip(centres, b, den, strict=True):
        want_b, want_a = digital.notch_aq(c, FS, a, q) if np.isfinite(c) else digital.PASS
        np.testing.assert_allclose(bb, want_b, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(dd, want_a, rtol=1e-14, atol=1e-15)
