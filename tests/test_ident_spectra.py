import numpy as np
from scipy import signal

from hexagcs.ident.spectra import coherence, frequency_response, psd


def test_psd_of_white_noise_is_flat_at_its_variance_density():
    rng = np.random.default_rng(0)
    x = 2.0 * rng.standard_normal(40000)
    f, p = psd(x, 100.0)
    # one-sided density of variance σ² over 0..fs/2 is 2σ²/fs
    assert abs(np.median(p[5:-5]) / (2 * 4.0 / 100.0) - 1) < 0.1


def test_coherence_one_for_noise_free_lti_and_low_for_independent():
    rng = np.random.default_rng(1)
    u = rng.standard_normal(20000)
    y = signal.lfilter([0.0, 0.5, 0.3], [1.0, -0.6], u)
    f, c = coherence(u, y, 50.0)
    assert np.min(c[1:]) > 0.98
    _, c2 = coherence(u, rng.standard_normal(u.size), 50.0)
    assert np.mean(c2) < 0.1


def test_h1_matches_the_filter_where_coherent():
    rng = np.random.default_rng(2)
    fs = 50.0
    u = rng.standard_normal(30000)
    b, a = [0.0, 0.2, 0.1], [1.0, -0.7]
    y = signal.lfilter(b, a, u) + 0.01 * rng.standard_normal(u.size)
    fr = frequency_response(u, y, fs)
    _, h_true = signal.freqz(b, a, worN=fr.f, fs=fs)
    assert fr.mask.mean() > 0.9
    err = np.abs(fr.H[fr.mask] - h_true[fr.mask]) / np.abs(h_true[fr.mask])
    # Hann windowing leaks a little; the estimate is within a few per cent
    assert np.median(err) < 0.03


def test_mask_excludes_incoherent_band():
    rng = np.random.default_rng(3)
    fs = 50.0
    u = signal.sosfiltfilt(signal.butter(6, 5.0, fs=fs, output="sos"), rng.standard_normal(30000))
    y = u + 0.05 * rng.standard_normal(u.size)  # beyond 5 Hz the output is only noise
    fr = frequency_response(u, y, fs)
    assert fr.mask[(fr.f > 0.5) & (fr.f < 3)].all()
    assert not fr.mask[fr.f > 15].any()
