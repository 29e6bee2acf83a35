import control as ct
import numpy as np
import pytest

from hexagcs.ident.arx import arx
from hexagcs.ident.d2c import c2d_zoh, d2c, d2c_tf
from hexagcs.ident.errors import IdentError


def zoh_coeffs(num, den, ts):
    """python-control's ZOH sampling, as MATLAB-style z⁻¹ arrays (b padded to len(a))."""
    gd = ct.sample_system(ct.tf(num, den), ts, method="zoh")
    b, a = np.asarray(gd.num[0][0], float), np.asarray(gd.den[0][0], float)
    return np.pad(b, (a.size - b.size, 0)) / a[0], a / a[0]


@pytest.mark.parametrize(
    "num, den, ts",
    [
        ([8.649], [1, 4.303, 0.6024], 1 / 60),  # (5.5)
        ([0.004117, 0.273], [1, 3.081, 0.6985], 0.02),  # (5.7)
        ([2.0, 1.0, 30.0], [1.0, 3.0, 40.0, 20.0], 0.01),  # complex pair and two zeros
        ([5.0], [1.0, -1.0], 0.05),  # an unstable pole
    ],
)
def test_d2c_inverts_zoh_sampling(num, den, ts):
    b, a = zoh_coeffs(num, den, ts)
    c = d2c_tf(b, a, ts)
    scale = den[0]
    assert c.den == pytest.approx(np.array(den) / scale, rel=1e-6)
    assert c.num == pytest.approx(np.array(num) / scale, rel=1e-6)
    assert c.delay == 0.0


def test_extra_samples_of_delay_become_input_delay():
    ts = 0.02
    b, a = zoh_coeffs([8.649], [1, 4.303, 0.6024], ts)
    b3 = np.concatenate(([0.0, 0.0], b))  # nk = 3: one sample is the hold's, two are delay
    c = d2c_tf(b3, a, ts)
    assert c.delay == pytest.approx(2 * ts)
    assert c.num == pytest.approx([8.649], rel=1e-6)


def test_round_trip_through_our_c2d_with_delay():
    ts = 1 / 60
    b, f = c2d_zoh([0.5, 8.649], [1, 4.303, 0.6024], 3 * ts, ts)
    c = d2c_tf(b, f, ts)
    assert c.num == pytest.approx([0.5, 8.649], rel=1e-6)
    assert c.delay == pytest.approx(3 * ts)


def test_direct_feedthrough_nk0():
    ts = 0.1
    b, a = zoh_coeffs([2.0, 3.0], [1.0, 1.5], ts)  # proper: b[0] != 0
    assert b[0] != 0
    c = d2c_tf(b, a, ts)
    assert c.num == pytest.approx([2.0, 3.0], rel=1e-6)
    assert c.delay == 0.0


def test_thesis_roll_model_numerator_is_reproduced():
    # REFERENCE.md §2: d2c of the printed (5.8) at 60 Hz gives the numerator of (5.9); the
    # denominator's low-frequency terms are not reproducible from the rounded print
    c = d2c_tf([0, 0.0002181], [1, -2.891, 2.82, -0.9299], 1 / 60)
    assert c.num == pytest.approx([0.004468, 0.8118, 49.01], rel=1e-3)
    assert c.den[:2] == pytest.approx([1.0, 4.36], rel=1e-3)


def test_poles_without_continuous_equivalent():
    with pytest.raises(IdentError, match="pole at z = 0"):
        d2c_tf([0, 1.0, 0.5], [1.0, -0.5], 0.1)
    with pytest.raises(IdentError, match="negative real axis"):
        d2c_tf([0, 1.0], [1.0, 0.5], 0.1)


def test_d2c_of_an_estimated_arx_model():
    ts = 0.02
    b, a = zoh_coeffs([8.649], [1, 4.303, 0.6024], ts)
    u = np.random.default_rng(0).standard_normal(3000)
    from scipy.signal import lfilter

    m = arx(u, lfilter(b, a, u), ts, 2, 2, 1)
    c = d2c(m)
    assert c.den == pytest.approx([1, 4.303, 0.6024], rel=1e-6)


@pytest.mark.parametrize("delay", [0.0, 0.3 / 60, 2.5 / 60])
def test_c2d_with_known_poles_equals_the_general_path(delay):
    # a process model P2DI: K/(s(1 + 0.5s)(1 + 0.05s)); its poles 0, −2, −20
    ts = 1 / 60
    den = np.convolve([1.0, 0.0], np.convolve([0.5, 1.0], [0.05, 1.0]))
    b, f = c2d_zoh([3.0], den, delay, ts)
    bp, fp = c2d_zoh([3.0], den, delay, ts, poles=np.array([0.0, -2.0, -20.0]))
    assert fp == pytest.approx(f, abs=1e-12) and bp == pytest.approx(b, abs=1e-12)
    # and both agree with python-control's sampling (whole-sample delays only)
    if delay == 0.0:
        bz, az = zoh_coeffs([3.0], den, ts)
        assert bp == pytest.approx(bz, abs=1e-12) and fp == pytest.approx(az, abs=1e-12)


def test_small_logm_agrees_with_scipy():
    from scipy import linalg

    from hexagcs.ident.d2c import logm_small

    rng = np.random.default_rng(3)
    for _ in range(200):
        k = int(rng.integers(1, 5))
        # A stable discrete system with its ZOH row: eigenvalues inside the unit circle
        # (complex pairs included) and the hold's eigenvalue 1.
        big = np.eye(k + 1)
        big[:k, :k] = rng.uniform(-0.9, 0.9, (k, k)) / np.sqrt(k)
        big[:k, k] = rng.standard_normal(k)
        if np.any(np.abs(np.linalg.eigvals(big[:k, :k]) + 1) < 0.05) or np.any(
            np.linalg.eigvals(big[:k, :k]).real <= 0
        ):
            continue
        np.testing.assert_allclose(logm_small(big), linalg.logm(big).real, atol=1e-9)
    # an integrator beside the hold: a defective matrix, left to scipy
    defective = np.array([[1.0, 1.0], [0.0, 1.0]])
    np.testing.assert_allclose(logm_small(defective), linalg.logm(defective), atol=1e-12)
