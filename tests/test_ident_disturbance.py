"""The disturbance's share of a record and the coherence weighting of the frequency-domain
fits: what the excitation explains of the output, and how little the rest may pull a fit."""

import numpy as np
import pytest
from scipy import signal

from hexagcs.ident.closedloop import MAX_WEIGHT, MIN_COHERENCE, coherence_weight, fit_tf
from hexagcs.ident.pipeline import DISTURBANCE_WARN, disturbance_warning
from hexagcs.ident.spectra import disturbance_share

FS = 50.0


def _record(noise: float, seed: int = 0, n: int = 30000):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    y = signal.lfilter([0.0, 0.5], [1.0, -0.5], x)
    return x, y + noise * np.std(y) * rng.standard_normal(n)


def test_a_record_the_excitation_alone_drove_has_no_disturbance():
    x, y = _record(0.0)
    assert disturbance_share(x, y, FS, (0.1, 20.0)) < 0.02


def test_the_share_is_the_disturbances_part_of_the_output_variance():
    # an independent disturbance of the response's own variance: half the output
    x, y = _record(1.0)
    assert disturbance_share(x, y, FS, (0.0, 25.0)) == pytest.approx(0.5, abs=0.05)
    # three times the response's variance; averaged over 15 segments the estimated
    # coherence of a weakly coherent record lies high by about (1 - γ²)²/15, here 0.04
    x, y = _record(np.sqrt(3.0), seed=1)
    assert disturbance_share(x, y, FS, (0.0, 25.0)) == pytest.approx(0.75 - 0.04, abs=0.03)


def test_the_share_grows_with_the_disturbance_and_counts_only_the_band():
    shares = [disturbance_share(*_record(k, seed=2), FS, (0.1, 20.0)) for k in (0.2, 0.6, 1.5)]
    assert shares == sorted(shares)
    x, y = _record(0.0, seed=3)
    # a disturbance above the band leaves the band's share alone
    hum = 5.0 * np.sin(2 * np.pi * 15.0 * np.arange(x.size) / FS)
    assert disturbance_share(x, y + hum, FS, (0.1, 5.0)) < 0.05
    assert disturbance_share(x, y + hum, FS, (0.1, 20.0)) > 0.5
    assert np.isnan(disturbance_share(x, np.zeros_like(y), FS, (0.1, 5.0)))


def test_a_short_record_is_averaged_not_taken_as_one_segment():
    # 12 s at 20 Hz, the smoke mission's chirp: one Welch segment would say coherence 1
    rng = np.random.default_rng(4)
    x = rng.standard_normal(240)
    y = rng.standard_normal(240)  # nothing of x in it
    assert disturbance_share(x, y, 20.0, (0.1, 5.0)) > 0.6


def test_the_warning_says_what_to_do():
    text = disturbance_warning(
        "roll", {"share": 0.62, "against": "excitation", "band_hz": [0.1, 5]}
    )
    assert text.startswith("roll: 62 %") and "longer or repeated chirp" in text
    assert 0.0 < DISTURBANCE_WARN < 1.0


def test_coherence_weight_trusts_coherent_bins_and_drops_the_rest():
    c = np.array([0.0, MIN_COHERENCE * 0.99, MIN_COHERENCE, 0.5, 0.9, 0.99, 1.0])
    w = coherence_weight(c)
    assert w[0] == 0.0 and w[1] == 0.0
    assert w[2] == pytest.approx(MIN_COHERENCE / (1 - MIN_COHERENCE))
    assert np.all(np.diff(w[2:]) >= 0)  # more coherence, more weight
    assert w[-1] == MAX_WEIGHT and w[-2] <= MAX_WEIGHT


def test_the_weighted_fit_holds_where_a_disturbance_spoils_part_of_the_band():
    # G(s) = 20/(s + 20): a band of bins made nonsense by a disturbance, with the low
    # coherence such bins have, pulls the unweighted fit off and the weighted one not.
    f = np.linspace(0.2, 8.0, 80)
    s = 2j * np.pi * f
    h_true = 20.0 / (s + 20.0)
    coh = np.full(f.size, 0.95)
    bad = (f > 1.0) & (f < 3.0)
    h = h_true.copy()
    h[bad] *= 3.0 * np.exp(1j * 1.0)
    coh[bad] = 0.35

    def gain_err(weight):
        fit = fit_tf(f, h, weight, 1, 0)
        g = np.polyval(fit.num, s) / np.polyval(fit.den, s) * np.exp(-s * fit.delay)
        return np.max(np.abs(20 * np.log10(np.abs(g / h_true))))  # dB, worst bin

    assert gain_err(coherence_weight(coh)) < 0.5
    assert gain_err(np.ones(f.size)) > 2.0 * gain_err(coherence_weight(coh))
