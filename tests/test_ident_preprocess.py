import numpy as np
import pytest

from hexagcs.errors import EXIT_FILE, HexaError
from hexagcs.ident.errors import IdentError
from hexagcs.ident.preprocess import (
    IdData,
    check_excitation,
    check_same_rate,
    detrend,
    lowpass,
    prepare,
    resample,
    split,
)

FS = 50.0


def record(n=1000, fs=FS, seed=0, **kw):
    rng = np.random.default_rng(seed)
    return IdData.from_arrays(rng.standard_normal(n), rng.standard_normal(n), 1 / fs, **kw)


def test_ident_error_is_a_file_error_with_exit_code_5():
    assert issubclass(IdentError, HexaError)
    assert IdentError.exit_code == EXIT_FILE == 5


def test_nan_is_reported_with_its_index():
    d = record()
    y = d.y.copy()
    y[17] = np.nan
    with pytest.raises(IdentError, match=r"y has 1 NaN/inf samples \(first at index 17\)"):
        IdData(t=d.t, u=d.u, y=y)


def test_inf_in_input_is_rejected():
    d = record()
    u = d.u.copy()
    u[3] = np.inf
    with pytest.raises(IdentError, match="u has 1 NaN/inf"):
        IdData(t=d.t, u=u, y=d.y)


def test_too_little_data():
    with pytest.raises(IdentError, match="too little data: 10 samples"):
        IdData.from_arrays(np.ones(10), np.ones(10), 0.02)


def test_mismatched_lengths():
    with pytest.raises(IdentError, match="differ in length"):
        IdData(t=np.arange(100) * 0.02, u=np.ones(100), y=np.ones(99))


def test_non_uniform_sampling():
    t = np.arange(200) * 0.02
    t[100:] += 0.005  # one long interval
    with pytest.raises(IdentError, match="non-uniform sampling.*index 99"):
        IdData(t=t, u=np.ones(200), y=np.ones(200))


def test_given_ts_must_match_time_stamps():
    with pytest.raises(IdentError, match="Ts = 0.01 s but the time stamps say 0.02 s"):
        IdData(t=np.arange(100) * 0.02, u=np.ones(100), y=np.ones(100), Ts=0.01)


def test_ts_inferred_and_column_vectors_accepted():
    t = np.arange(100) * 0.02
    d = IdData(t=t, u=np.ones((100, 1)), y=np.zeros((1, 100)))
    assert d.Ts == pytest.approx(0.02)
    assert d.u.shape == d.y.shape == (100,)


def test_mismatched_rates():
    check_same_rate(record(fs=50), record(fs=50))
    with pytest.raises(IdentError, match="mismatched sample rates.*50 Hz.*60 Hz"):
        check_same_rate(record(fs=50, name="a"), record(fs=60, name="b"))


def test_no_excitation_constant_input():
    d = IdData.from_arrays(np.full(500, 3.0), np.random.default_rng(0).standard_normal(500), 0.02)
    with pytest.raises(IdentError, match="constant, no excitation"):
        check_excitation(d, (0.1, 5.0))


def test_no_excitation_in_band():
    t = np.arange(3000) / FS
    u = np.sin(2 * np.pi * 15.0 * t)  # all power at 15 Hz
    d = IdData.from_arrays(u, u, 1 / FS)
    with pytest.raises(IdentError, match="no excitation in 0.1–5 Hz"):
        check_excitation(d, (0.1, 5.0))
    assert check_excitation(d, (10.0, 20.0)) > 0.9


def test_lowpass_is_zero_phase_and_removes_high_frequencies():
    t = np.arange(5000) / FS
    slow = np.sin(2 * np.pi * 1.0 * t)
    fast = np.sin(2 * np.pi * 12.0 * t)
    d = IdData.from_arrays(slow + fast, slow, 1 / FS)
    out = lowpass(d, 5.0, order=10)
    mid = slice(500, -500)  # away from the edges
    # no delay: the 1 Hz component comes out in phase, and 12 Hz is gone
    assert np.max(np.abs(out.u[mid] - slow[mid])) < 1e-3
    assert np.max(np.abs(out.y[mid] - slow[mid])) < 1e-3


def test_lowpass_cutoff_must_be_below_nyquist():
    with pytest.raises(IdentError, match="must lie in"):
        lowpass(record(), 30.0)


def test_prepare_uses_axis_cutoff():
    t = np.arange(4000) / FS
    u = np.sin(2 * np.pi * 3.0 * t)
    roll = prepare(IdData.from_arrays(u, u, 1 / FS, axis="roll"))
    yaw = prepare(IdData.from_arrays(u, u, 1 / FS, axis="yaw"))
    mid = slice(500, -500)
    assert np.std(roll.u[mid]) > 0.6  # 3 Hz passes a 5 Hz low-pass
    assert np.std(yaw.u[mid]) < 0.05  # and not a 2 Hz one


def test_detrend_removes_mean_and_line():
    t = np.arange(500) * 0.02
    d = IdData.from_arrays(2.0 + 0.5 * t, 1.0 + np.zeros(500), 0.02)
    c = detrend(d, "constant")
    assert abs(c.u.mean()) < 1e-12 and abs(c.y.mean()) < 1e-12
    lin = detrend(d, "linear")
    assert np.max(np.abs(lin.u)) < 1e-9
    with pytest.raises(IdentError):
        detrend(d, "quadratic")


def test_resample_to_lower_rate():
    t = np.arange(6000) / 60.0
    u = np.sin(2 * np.pi * 0.5 * t)
    d = IdData(t=t, u=u, y=2 * u)
    r = resample(d, 50.0)
    assert r.Ts == pytest.approx(0.02)
    assert r.t[-1] <= t[-1] + 1e-12
    expect = np.sin(2 * np.pi * 0.5 * r.t)
    assert np.max(np.abs(r.u[100:-100] - expect[100:-100])) < 2e-3
    assert np.allclose(r.y, 2 * r.u)


def test_split_two_thirds():
    d = record(n=900, name="run")
    est, val = split(d)
    assert (est.N, val.N) == (600, 300)
    assert est.t[-1] < val.t[0]
    assert est.name == "run[est]"
    with pytest.raises(IdentError):
        split(d, 1.5)
