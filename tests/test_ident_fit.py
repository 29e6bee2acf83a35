"""Validation fits against an independent computation: the model's state-space realisation
simulated with scipy.signal.dlsim from the initial state and offsets that fit best."""

import json

import numpy as np
import pytest
from scipy import signal

from hexagcs.cli import main
from hexagcs.ident.model import Model
from hexagcs.ident.synthetic import exp_chirp, plant_data
from hexagcs.ident.validate import compare, fit_percent

TS = 1 / 60


def _doublets(duration: float, starts: tuple[float, ...], amplitude: float) -> np.ndarray:
    t = np.arange(int(round(duration / TS))) * TS
    u = np.zeros(t.size)
    for t0 in starts:
        u[(t >= t0) & (t < t0 + 1)] = amplitude
        u[(t >= t0 + 1) & (t < t0 + 2)] = -amplitude
    return u


def _write(path, t, u, y):
    np.savetxt(path, np.column_stack([t, u, y]), delimiter=",", header="t,u,y", comments="")
    return path


def _ident(capsys, est, val):
    code = main(["--json", "ident", str(est), "--validate", str(val), "--structure", "arx",
                 "--orders", "2", "2", "1"])  # fmt: skip
    assert code == 0
    (m,) = json.loads(capsys.readouterr().out)["models"]
    return m


def _lowpassed(x: np.ndarray) -> np.ndarray:
    """What the command's preparation does to a record besides removing its mean (§5.3.1)."""
    return signal.sosfiltfilt(signal.butter(10, 5.0, fs=1 / TS, output="sos"), x)


def _dlsim_fit(b, a, u, y, estimate: bool) -> float:
    """Fit % of the model b/a (powers of z⁻¹) on the record as it is, by state space.

    With ``estimate``, the initial state and constants δu, δy (y − δy = G·(u + δu)) are
    chosen by least squares over the dlsim responses to each unit initial state, to a unit
    input and to a constant output.
    """
    # b and a have equal length here: as polynomials in z they are the same coefficients
    sys = signal.dlti(*signal.tf2ss(np.trim_zeros(b, "f"), a), dt=TS)
    n = y.size
    t = np.arange(n) * TS

    def out(inp, x0=None):
        return sys.output(inp, t, x0=x0)[1].ravel()

    sim = out(u)
    if not estimate:
        return fit_percent(y, sim)
    order = sys.A.shape[0]
    cols = [out(np.zeros(n), np.eye(order)[i]) for i in range(order)]
    cols += [out(np.ones(n)), np.ones(n)]
    basis = np.column_stack(cols)
    coef = np.linalg.lstsq(basis, y - sim, rcond=None)[0]
    return fit_percent(y, sim + basis @ coef)


@pytest.fixture(scope="module")
def est_record():
    return plant_data(exp_chirp(0.1, 5, 60, 60, seed=0), TS, noise_std=0.002, seed=1)


def test_fit_of_a_record_from_rest_is_that_of_the_record_as_recorded(tmp_path, capsys, est_record):
    est = _write(tmp_path / "est.csv", est_record.t, est_record.u, est_record.y)
    rest = plant_data(_doublets(20, (2, 8, 14), 0.3), TS, noise_std=0.002, seed=5)
    val = _write(tmp_path / "val.csv", rest.t, rest.u, rest.y)
    m = _ident(capsys, est, val)  # the default detrend removes both records' means
    assert m["fit_initial"] == "state+offsets"
    # the record starts from rest at zero: simulated from rest, as recorded, no estimation
    u, y = _lowpassed(rest.u), _lowpassed(rest.y)  # keeping their level
    as_recorded = _dlsim_fit(m["b"], m["a"], u, y, estimate=False)
    assert as_recorded > 99.0
    assert m["fit_sim"] == pytest.approx(_dlsim_fit(m["b"], m["a"], u, y, True), abs=1e-6)
    # two constants and two states take a little of the noise, nothing more
    assert as_recorded - 1e-6 <= m["fit_sim"] < as_recorded + 0.1


def test_fit_of_a_record_under_way_with_an_operating_point(tmp_path, capsys, est_record):
    est = _write(tmp_path / "est.csv", est_record.t, est_record.u, est_record.y)
    u = _doublets(30, (3, 12, 21), 0.3) + 0.2 * np.sin(np.arange(int(30 / TS)) * TS * 1.3)
    clean = plant_data(u, TS).y
    noisy = clean + 0.002 * np.random.default_rng(6).standard_normal(clean.size)
    cut = int(10 / TS)  # the record starts 10 s in, with the plant moving
    u0, y0 = 0.05, 0.4  # the trim of the input and a rate bias
    uu, yy = u[cut:] + u0, noisy[cut:] + y0
    val = _write(tmp_path / "val.csv", np.arange(uu.size) * TS, uu, yy)
    m = _ident(capsys, est, val)
    independent = _dlsim_fit(m["b"], m["a"], _lowpassed(uu), _lowpassed(yy), estimate=True)
    assert m["fit_sim"] == pytest.approx(independent, abs=1e-6)
    # the true plant from its true state and operating point: only the noise is left
    truth = fit_percent(_lowpassed(yy), _lowpassed(clean[cut:] + y0))
    assert truth - 0.5 < m["fit_sim"] < truth + 0.1


def test_offsets_follow_an_integrator_through_removed_means():
    # K/s behind a lag: the mean removed from u of a record from rest integrates to a ramp,
    # which no initial state gives, but an input offset does
    b, f = [0.0, 0.01, 0.008], np.convolve([1.0, -1.0], [1.0, -0.7])
    m = Model(structure="oe", orders={"nb": 2, "nf": 2, "nk": 1}, Ts=TS, a=[1], b=b, f=f)
    u = np.where(np.arange(int(9 / TS)) * TS < 2, 1.0, 0.0)  # a pulse: the mean is not 0
    y = signal.lfilter(b, f, u)
    ud, yd = u - u.mean(), y - y.mean()
    assert compare(m, ud, yd, offsets=True)[0] > 99.999
    assert compare(m, ud, yd)[0] < 90  # the initial state alone, MATLAB compare's default
    assert compare(m, u, y, initial="zero")[0] > 99.999


def test_records_at_trim_keep_matlabs_initial_state_only(est_record):
    from dataclasses import replace

    from hexagcs.ident.pipeline import identify

    val = plant_data(_doublets(20, (2, 8, 14), 0.3), TS, noise_std=0.002, seed=5)
    trimmed = identify(replace(est_record, at_trim=True), "arx", [2, 2, 1],
                       validation=replace(val, at_trim=True))  # fmt: skip
    meaned = identify(est_record, "arx", [2, 2, 1], validation=val)
    assert trimmed.models[0].fit_initial == "state"  # nothing was removed
    assert meaned.models[0].fit_initial == "state+offsets"
    assert meaned.models[0].fit_sim == pytest.approx(trimmed.models[0].fit_sim, abs=0.05)
