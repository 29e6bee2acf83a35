"""Excitation signals of §5.2: chirp, doublet, step, multisine."""

import numpy as np
import pytest
from scipy import signal

from sitl.flight import excitation as ex


def test_chirp_starts_with_a_full_period_of_the_lowest_frequency():
    fs = 100.0
    t = np.arange(0, 60, 1 / fs)
    x = ex.chirp(t, 0.1, 5.0, 60.0)
    first = t < 10.0
    np.testing.assert_allclose(x[first], np.sin(2 * np.pi * 0.1 * t[first]), atol=1e-12)
    f_inst = ex.chirp_frequency(t, 0.1, 5.0, 60.0)
    assert f_inst[0] == 0.1 and f_inst[-1] == pytest.approx(5.0, rel=1e-3)
    assert np.all(np.diff(f_inst) >= 0)


def test_chirp_spectrum_covers_its_band():
    fs = 50.0
    t = np.arange(0, 300, 1 / fs)
    x = ex.chirp(t, 0.1, 5.0, 300.0)
    f, pxx = signal.welch(x, fs=fs, nperseg=4096)
    in_band = (f >= 0.08) & (f <= 5.1)
    out_band = f >= 7.0
    assert np.sum(pxx[in_band]) / np.sum(pxx) > 0.97
    assert np.max(pxx[out_band]) < 1e-3 * np.median(pxx[in_band])


def test_doublet_is_symmetric_zero_mean():
    t = np.arange(0, 7, 0.01)
    d = ex.doublet(t, 1.0)
    assert np.sum(d) * 0.01 == pytest.approx(0.0, abs=1e-9)
    assert set(np.unique(d)) == {-1.0, 0.0, 1.0}
    # the second half mirrors the first
    first, second = d[(t >= 0) & (t < 2)], d[(t >= 4) & (t < 6)]
    np.testing.assert_array_equal(first, -second)


def test_multisine_has_low_crest_factor():
    fs = 100.0
    t = np.arange(0, 100, 1 / fs)
    x = ex.multisine(t, 0.1, 5.0, 100.0, n_tones=30)
    crest = np.max(np.abs(x)) / np.sqrt(np.mean(x**2))
    assert crest < 2.0  # random phases typically give ≈ 3


def test_generate_adds_seeded_noise_as_fraction_of_amplitude():
    t = np.arange(0, 100, 0.02)
    a = ex.generate(ex.SIG_CHIRP, t, 15.0, 0.1, 5.0, 100.0, noise=0.1, rng=np.random.default_rng(1))
    b = ex.generate(ex.SIG_CHIRP, t, 15.0, 0.1, 5.0, 100.0, noise=0.1, rng=np.random.default_rng(1))
    clean = ex.generate(ex.SIG_CHIRP, t, 15.0, 0.1, 5.0, 100.0)
    np.testing.assert_array_equal(a, b)
    assert np.std(a - clean) == pytest.approx(1.5, rel=0.05)


def test_fade_envelope():
    t = np.linspace(0, 10, 1001)
    env = ex.fade(t, 10.0, 2.0, 1.0)
    assert env[0] == pytest.approx(0.0) and env[-1] == pytest.approx(0.0)
    assert np.all(env[(t > 2) & (t < 9)] == 1.0)


def test_noise_filter_is_scipys_butterworth_without_importing_scipy_signal():
    import subprocess
    import sys

    x = np.random.default_rng(3).standard_normal(5000)
    for fc, fs in ((1.0, 60.0), (5.0, 400.0), (20.0, 60.0)):
        ref = signal.sosfilt(signal.butter(2, fc, fs=fs, output="sos"), x)
        assert np.max(np.abs(ex.butter2_lowpass(x, fc, fs) - ref)) < 1e-12
    # Entering SYSTEMID with noise must not import scipy.signal inside the control loop
    # (seconds on a busy machine, with the mode change unanswered meanwhile).
    code = (
        "import sys, numpy as np\n"
        "from sitl.flight import excitation as exc\n"
        "t = np.arange(6000) / 60\n"
        "exc.generate(0, t, 10, 0.2, 3, 90, 1, 1, 1, 0.1, np.random.default_rng(0))\n"
        "print('scipy.signal' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr
