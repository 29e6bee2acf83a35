"""The IMU's vibration and onboard filters: the compiled path against the readable one,
both against ArduPilot's filters as hexagcs models them, and off = the plain path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexagcs.filters import digital
from sitl import imu
from sitl.core import SimCore, full_rotor_speed
from sitl.fast import imu as fimu
from sitl.fast import layout as L
from sitl.params import defaults

VIB = {
    "SIM_VIB_MOT_MAX": 20.0,
    "SIM_VIB_MOT_HMNC": 7,
    "SIM_VIB_MOT_MULT": 0.6,
    "SIM_VIB_FREQ_X": 230.0,
    "SIM_VIB_FREQ_Z": 150.0,
}
NOTCH = {
    "INS_HNTCH_ENABLE": 1,
    "INS_HNTCH_MODE": 1,
    "INS_HNTCH_FREQ": 64.0,
    "INS_HNTCH_REF": 0.55,
    "INS_HNTCH_BW": 32.0,
    "INS_HNTCH_HMNCS": 3,
    "INS_HNTCH_FM_RAT": 0.8,
}


def _params(**extra):
    p = defaults()
    p.update(extra)
    return p


def _hover_inputs(n: int) -> np.ndarray:
    inp = np.zeros((n, L.IN_SIZE))
    inp[:, L.IN_ARMED] = 1.0
    inp[:, L.IN_MODE] = 0
    inp[:, L.IN_THR] = 0.62
    inp[n // 3 : n // 2, L.IN_ROLL] = 0.3
    inp[n // 2 :, L.IN_THR] = 0.7  # climbing: the throttle notch moves
    return inp


def test_everything_off_by_default_packs_nothing():
    core = SimCore(defaults())
    assert not imu.full_path(defaults())
    assert not np.any(core.pp[L.PP_IMU_EXT :])
    assert core.imu_samples.shape == (0, L.N_IMU)


@pytest.mark.parametrize("noise", [0, 1])
def test_full_path_with_nothing_on_flies_as_the_plain_path(noise):
    """The IMU record alone takes the full path: its records must be the plain path's, bit
    for bit (the same sums in the same order), and its post-filter samples what the rate
    loop read."""
    inputs = _hover_inputs(240)
    plain = SimCore(_params(SIM_SENS_NOISE=noise, SIM_WIND_TURB=0.5), seed=3)
    full = SimCore(_params(SIM_SENS_NOISE=noise, SIM_WIND_TURB=0.5, INS_RAW_LOG_OPT=8), seed=3)
    a, b = plain.run(inputs), full.run(inputs)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(plain.x, full.x)
    s = full.imu_samples.reshape(len(inputs), full.nsub, L.N_IMU)
    # the rate loop of period k reads the last sample of period k - 1
    np.testing.assert_array_equal(s[:-1, -1, 3:], b[1:, L.R_P : L.R_P + 3])


def test_vibration_kernel_matches_reference():
    p = _params(**VIB)
    core = SimCore(p, seed=4)
    rng = np.random.default_rng(1)
    omega = 400.0 + np.cumsum(rng.normal(0, 2.0, 3000))
    aux = core.aux.copy()
    out = np.zeros(3)
    got = np.empty((omega.size, 3))
    for i, w in enumerate(omega):
        fimu.vibration(w, aux, core.pp, out)
        got[i] = out
    want = imu.vibration_series(p, omega, core.dt, full_rotor_speed(core.plant), core.vib_phases)
    np.testing.assert_allclose(got, want, atol=1e-9)
    # amplitudes: harmonic n at MAX MULT^(n-1) (omega/omega_max)^2, in rad/s
    w0, n = 400.0, 5400
    const = imu.vibration_series(p, np.full(n, w0), core.dt, full_rotor_speed(core.plant),
                                 core.vib_phases)[:, 1]  # fmt: skip
    phi = np.arange(1, n + 1) * w0 * core.dt
    scale = (w0 / full_rotor_speed(core.plant)) ** 2
    for h in (1, 2, 3, 4):
        amp = 2 * np.abs(np.mean(const * np.exp(-1j * h * phi)))
        want = math.radians(20.0) * 0.6 ** (h - 1) * scale if h <= 3 else 0.0
        assert amp == pytest.approx(want, abs=2e-3), h


def test_vibration_is_seeded():
    p = _params(**VIB, SIM_SENS_NOISE=0)
    inputs = _hover_inputs(120)
    a = SimCore(p, seed=5).run(inputs)
    b = SimCore(p, seed=5).run(inputs)
    c = SimCore(p, seed=6).run(inputs)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[:, L.R_P], c[:, L.R_P])


def test_lowpass2p_agrees_with_hexagcs():
    fs, fc = 540.0, 20.0
    x = np.random.default_rng(2).normal(size=2000) + 0.3
    ref = imu.LowPass2p(fc, fs)
    mine = np.array([ref.apply(v) for v in x])
    want, _ = digital.apply([digital.lowpass2p(fc, fs)], x)
    np.testing.assert_allclose(mine, want, atol=1e-12)
    b0, a1, a2 = imu.lowpass2p_coefficients(fc, fs)
    b, a = digital.lowpass2p(fc, fs)
    np.testing.assert_allclose([b0, 2 * b0, b0, a1, a2], [*b, a[1], a[2]], rtol=1e-14)


def _harmonic_notch_reference(x, fund, step, fs, p):
    """The readable harmonic notch, moved every ``step`` samples to ``fund[i]``."""
    hn = imu.HarmonicNotch(
        p["INS_HNTCH_FREQ"], p["INS_HNTCH_BW"], p["INS_HNTCH_ATT"], p["INS_HNTCH_HMNCS"], fs
    )
    y = np.empty_like(x)
    for i, v in enumerate(x):
        if i % step == 0:
            hn.update(fund[i])
        y[i] = hn.apply(v)
    return y


def test_harmonic_notch_agrees_with_hexagcs():
    """Throttle-following, slewed by 5 % per update: the readable notch and hexagcs's model
    of ArduPilot's on the same input and the same centres."""
    fs, step = 540.0, 9
    p = _params(**NOTCH)
    t = np.arange(6000) / fs
    rng = np.random.default_rng(3)
    x = np.sin(2 * np.pi * 64 * t) + 0.5 * np.sin(2 * np.pi * 131 * t) + rng.normal(0, 0.2, t.size)
    thr = 0.55 + 0.15 * np.sin(2 * np.pi * 0.5 * t)
    fund = digital.throttle_centre(64.0, 0.55, thr, 0.8)
    np.testing.assert_allclose(
        fund[::step], [imu.notch_fundamental(p, th, 0.0) for th in thr[::step]], rtol=1e-14
    )
    mine = _harmonic_notch_reference(x, fund, step, fs, p)
    want = digital.harmonic_notch_apply(
        x, fs, fund, 32.0, 40.0, 3, update_hz=fs / step, base_hz=64.0
    )
    np.testing.assert_allclose(mine, want, atol=1e-9)
    # and it does notch: the 64 Hz line is gone where the notch sits on it
    still = np.abs(thr - 0.55) < 0.01
    assert np.std(mine[still]) < 0.5 * np.std(x[still])


def test_kernel_filters_match_the_reference():
    """The kernel's recorded pre-filter gyro through the readable notch (following the
    logged throttle, once per period) and LowPassFilter2p gives its post-filter gyro."""
    p = _params(**VIB, **NOTCH, INS_GYRO_FLT_ORD=2, INS_RAW_LOG_OPT=8, SIM_SENS_NOISE=1)
    core = SimCore(p, seed=2)
    inputs = _hover_inputs(300)
    rec = core.run(inputs)
    fs = core.imu_rate_hz
    s = core.imu_samples
    thr = np.clip((rec[:, L.R_UW] + 100) / 200, 0, 1)
    fund = np.repeat([imu.notch_fundamental(p, th, 0.0) for th in thr], core.nsub)
    for j in range(3):
        notched = _harmonic_notch_reference(s[:, j], fund, core.nsub, fs, p)
        lp = imu.LowPass2p(p["INS_GYRO_FILTER"], fs)
        want = np.array([lp.apply(v) for v in notched])
        np.testing.assert_allclose(s[:, 3 + j], want, atol=1e-9)
    # the vibration is on the pre-filter gyro and mostly gone after the filters
    f = np.fft.rfftfreq(len(s), 1 / fs)
    power = np.abs(np.fft.rfft(s, axis=0)) ** 2
    above = power[f > 50].sum(0)
    assert np.all(above[:3] > 1e3 * above[3:]), above  # 30 dB and more


def test_rotor_speed_notch_follows_the_rotors():
    p = _params(
        **{**VIB, **NOTCH, "INS_HNTCH_MODE": 3, "INS_HNTCH_REF": 1.0, "INS_HNTCH_FREQ": 40.0}
    )
    core = SimCore(p, seed=2)
    core.run(_hover_inputs(120))
    w = fimu.mean_rotor_speed(core.x, core.n_rotors)
    centre = core.aux[L.AX_NOTCH + L.NOTCH_CENTRE]
    assert centre == pytest.approx(w / (2 * np.pi), rel=0.06)  # one period of slew behind
    second = core.aux[L.AX_NOTCH + L.NOTCH_STRIDE + L.NOTCH_CENTRE]
    assert second == pytest.approx(2 * centre, rel=0.06)


@pytest.mark.parametrize(("opt", "kinds"), [(1, [(0, 0)]), (4, [(0, 3)]), (8, [(0, 0), (1, 3)])])
def test_gyro_records_as_ins_raw_log_opt_asks(opt, kinds):
    from sitl.logschema import gyro_columns

    nsub, fs = 3, 180.0
    t = np.array([1_000_000, 1_016_667], dtype=np.uint64)
    samples = np.arange(2 * nsub * L.N_IMU, dtype=float).reshape(-1, L.N_IMU)
    time_us, inst, sample_us, gx, gy, gz = gyro_columns(t, samples, nsub, fs, opt)
    assert np.all(np.diff(sample_us.astype(np.int64)) >= 0) and np.array_equal(time_us, sample_us)
    want_t = (t[:, None] + np.rint(np.arange(1, nsub + 1) * 1e6 / fs)).reshape(-1)
    for i, col in kinds:
        sel = inst == i
        np.testing.assert_array_equal(sample_us[sel], want_t)
        np.testing.assert_array_equal(np.stack([gx, gy, gz], 1)[sel], samples[:, col : col + 3])
    assert set(inst) == {i for i, _ in kinds}
    assert gyro_columns(t, samples, nsub, fs, 0) is None
