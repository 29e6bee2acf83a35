"""Closed-loop identification (hexagcs.ident.closedloop): on a simulated rate loop with a
known plant and controller and coloured sensor noise fed back through the controller, the
direct estimate is biased and the indirect, two-stage and frequency-domain methods are not;
judged against the true plant over 0.3-4 Hz."""

from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

from hexagcs.autopilots.hexa_sitl.controller import hexa_sitl_loop
from hexagcs.autopilots.hexa_sitl.controller import pid_poly as _pid_poly
from hexagcs.ident import IdData, identify
from hexagcs.ident.closedloop import KnownLoop, fit_tf, window_fit
from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import ContinuousModel
from hexagcs.ident.truth import truth_response

TS = 1 / 60
# the roll-rate plant of hexa-sitl, roughly: an integrator behind the motor lag, a delay
TRUTH = ContinuousModel(np.array([0.35 / 0.23]), np.array([1.0, 1 / 0.23, 0.0]), 0.013)
PID = _pid_poly(10.0, 5.0, 2.0, 0.02, TS)
LOOP = KnownLoop(*PID, *PID, TS, "test rate PID")
BAND = (0.3, 4.0)


def _fly(n: int, seed: int, noise: float = 0.02) -> IdData:
    """The plant in the loop u = C·(r − y − v), v AR(1)-coloured sensor noise."""
    rng = np.random.default_rng(seed)
    b, f = c2d_zoh(TRUTH.num, TRUTH.den, TRUTH.delay, TS)
    cn, cd = PID
    r = signal.lfilter(*signal.butter(2, 6.0, fs=1 / TS), rng.standard_normal(n))
    v = noise * signal.lfilter([1.0], [1.0, -0.95], rng.standard_normal(n))
    y, u, e = np.zeros(n), np.zeros(n), np.zeros(n)
    for k in range(n):
        # b[0] = 0 (the hold and the delay): y[k] depends on u up to k − 1 only
        y[k] = sum(b[i] * u[k - i] for i in range(1, len(b)) if k >= i)
        y[k] -= sum(f[i] * y[k - i] for i in range(1, len(f)) if k >= i)
        e[k] = r[k] - y[k] - v[k]
        u[k] = sum(cn[i] * e[k - i] for i in range(len(cn)) if k >= i)
        u[k] = (u[k] - sum(cd[i] * u[k - i] for i in range(1, len(cd)) if k >= i)) / cd[0]
    return IdData.from_arrays(u, y + v, TS, r=r, loop=LOOP, at_trim=True, axis="roll")


@pytest.fixture(scope="module")
def records():
    return _fly(12000, 1), _fly(4000, 2)


def _error(est, val, structure):
    r = identify(est, structure, validation=val, truth=TRUTH, band_hz=BAND, prepare_data=False)
    tc = r.truth[r.models[0].name]
    return tc.mag_max_db, tc.phase_max_deg


def test_direct_estimate_is_biased_by_the_fed_back_noise(records):
    mag, ph = _error(*records, "arx")
    assert mag > 3.0 and ph > 15.0, (mag, ph)


@pytest.mark.parametrize("structure", ["fd", "indirect", "twostage"])
def test_closed_loop_methods_are_not(records, structure):
    mag, ph = _error(*records, structure)
    assert mag < 1.0 and ph < 5.0, (structure, mag, ph)


def test_without_the_excitation_the_closed_loop_methods_are_refused(records):
    est, val = records
    bare = IdData.from_arrays(est.u, est.y, TS)
    with pytest.raises(IdentError, match="needs the excitation"):
        identify(bare, "fd", prepare_data=False)
    # by default they are left out, and the direct structures still run
    r = identify(bare, ["arx"], prepare_data=False)
    assert r.choice["method"] == "direct" and "highest" in r.choice["reason"]


def test_default_identification_names_the_winner_and_why(records):
    est, val = records
    r = identify(est, ["arx", "fd"], validation=val, prepare_data=False, band_hz=BAND)
    assert r.best.structure == "fd", r.choice
    assert r.choice["model"] == r.best.name and "coherence" in r.choice["method"]


def test_fit_tf_recovers_a_transfer_function_with_delay():
    f = np.geomspace(0.2, 5.0, 80)
    h = truth_response(TRUTH, f)[0]
    fit = fit_tf(f, h, np.ones(f.size), 2, 0)
    assert fit.delay == pytest.approx(TRUTH.delay, abs=1e-4)
    np.testing.assert_allclose(fit.den, TRUTH.den, rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(fit.num, TRUTH.num, rtol=1e-3)


def test_hexa_sitl_loop_is_the_vehicles_pid():
    from hexagcs.autopilots.hexa_sitl.controller import discrete_pid_response
    from sitl.headless import merged_params

    params = merged_params({"SID_POSHOLD": 0})
    loop = hexa_sitl_loop(params, "yaw", "rate")
    w = np.linspace(1.0, 100.0, 30)
    c = discrete_pid_response(60.0, 0.0, 120.0, 120.0 * 0.001, 1 / 60, w)
    np.testing.assert_allclose(loop.from_r(w), c, rtol=1e-9)
    roll = hexa_sitl_loop(params, "roll", "angle")
    c = discrete_pid_response(10.0, 0.0, 20.0, 0.02, 1 / 60, w)
    np.testing.assert_allclose(roll.from_r(w), 4.0 * c, rtol=1e-9)
    integ = (1 / 60) / (1 - np.exp(-1j * w / 60))
    np.testing.assert_allclose(roll.from_y(w), c * (1 + 4.0 * integ), rtol=1e-9)
    with pytest.raises(IdentError, match="yaw has no angle loop"):
        hexa_sitl_loop(params, "yaw", "angle")
    # the position hold closes a loop around roll and pitch that this does not model
    with pytest.raises(IdentError, match="position hold"):
        hexa_sitl_loop(merged_params({"SID_POSHOLD": 1}), "roll", "output")
    assert hexa_sitl_loop(merged_params({"SID_POSHOLD": 1}), "yaw", "output").r_num == (1.0,)


def test_an_unstable_model_is_judged_over_windows_and_said_to_diverge():
    from hexagcs.ident.model import Model
    from hexagcs.ident.pipeline import evaluate

    rng = np.random.default_rng(3)
    u = rng.standard_normal(15000)
    stable = ContinuousModel(np.array([1.0]), np.array([1.0, 0.5]), 0.0)
    b, f = c2d_zoh(stable.num, stable.den, 0.0, 0.02)
    y = signal.lfilter(b, f, u)
    # the same model with its pole mirrored into the right half plane
    bu, fu = c2d_zoh(stable.num, np.array([1.0, -0.5]), 0.0, 0.02)
    m = Model("arx", {"na": 1, "nb": 1, "nk": 1}, 0.02, a=fu, b=bu)
    data = IdData.from_arrays(u, y, 0.02)
    evaluate(m, data, data)
    assert m.unstable and m.diverges
    # judged over windows: finite, a number that means something (not -4.5e119 %)
    assert m.fit_sim == pytest.approx(m.fit_window)
    assert -100.0 < m.fit_est < 100.0 and -100.0 < m.fit_sim < 100.0, (m.fit_est, m.fit_sim)
    assert window_fit(m, u, y) == pytest.approx(m.fit_sim)


def test_the_pid_polynomial_is_the_pid_the_vehicle_flies():
    """pid_poly (and the frequency response made from it) against hexa-sitl's own PID
    update, run in the time domain within its limits: one model of (4.3)–(4.5)."""
    from scipy import signal as sps

    from hexagcs.autopilots.hexa_sitl.controller import HexaSitlPID

    kp, ki, kd, tf, ts = 10.0, 5.0, 2.0, 0.02, TS
    pid = HexaSitlPID(kp, ki, kd, tf=tf, imax=1e9, out_max=1e9, rate_hz=1 / ts)
    rng = np.random.default_rng(4)
    e = rng.standard_normal(400)
    flown = np.array([pid.update(x, 0.0) for x in e])
    num, den = _pid_poly(kp, ki, kd, tf, ts)
    np.testing.assert_allclose(sps.lfilter(num, den, e), flown, rtol=1e-9, atol=1e-9)


def _fly_weighted(n: int, seed: int, c_r, c_y, loop: KnownLoop, noise: float = 0.02) -> IdData:
    """The plant in the loop u = C_r·r − C_y·(y + v): a PID with set-point weights."""
    rng = np.random.default_rng(seed)
    b, f = c2d_zoh(TRUTH.num, TRUTH.den, TRUTH.delay, TS)
    (rn, cd), (yn, _) = c_r, c_y
    r = signal.lfilter(*signal.butter(2, 6.0, fs=1 / TS), rng.standard_normal(n))
    v = noise * signal.lfilter([1.0], [1.0, -0.95], rng.standard_normal(n))
    y, u, m = np.zeros(n), np.zeros(n), np.zeros(n)
    for k in range(n):
        y[k] = sum(b[i] * u[k - i] for i in range(1, len(b)) if k >= i)
        y[k] -= sum(f[i] * y[k - i] for i in range(1, len(f)) if k >= i)
        m[k] = y[k] + v[k]
        acc = sum(rn[i] * r[k - i] - yn[i] * m[k - i] for i in range(len(rn)) if k >= i)
        u[k] = (acc - sum(cd[i] * u[k - i] for i in range(1, len(cd)) if k >= i)) / cd[0]
    return IdData.from_arrays(u, m, TS, r=r, loop=loop, at_trim=True, axis="roll")


def test_a_weighted_pid_is_two_controller_polynomials_and_its_plant_is_recovered():
    """hexa-sitl's rate PID with set-point weights SPP 0.5 and SPW 0: the known loop's
    C_r and C_y are the vehicle's PID (its time-domain update) and the indirect fit
    through them recovers the plant; through the unweighted PID it would not."""
    from hexagcs.autopilots.hexa_sitl.controller import HexaSitlPID, pid_polys
    from sitl.headless import merged_params

    weights = {"SPP": 0.5, "SPW": 0.0}
    params = merged_params(
        {"SID_POSHOLD": 0}
        | {f"ATC_RAT_{x}_{k}": v for x in ("RLL", "YAW") for k, v in weights.items()}
    )
    # yaw's rate loop alone: its polynomials are the PID the vehicle flies, in the time domain
    kp, kd, mu = (params[f"ATC_RAT_YAW_{k}"] for k in ("P", "D", "MU"))
    rate = hexa_sitl_loop(params, "yaw", "rate")
    assert "SPP 0.5 SPW 0" in rate.description
    pid = HexaSitlPID(kp, 0.0, kd, tf=kd * mu, spw=0.0, spp=0.5, imax=1e9, out_max=1e9)
    rng = np.random.default_rng(5)
    r, ym = rng.standard_normal(200), rng.standard_normal(200)
    u = np.array([pid.update(a, b) for a, b in zip(r, ym, strict=True)])
    want = signal.lfilter(rate.r_num, rate.r_den, r) - signal.lfilter(rate.y_num, rate.y_den, ym)
    np.testing.assert_allclose(u, want, rtol=1e-9, atol=1e-9)
    kp, kd, mu = (params[f"ATC_RAT_RLL_{k}"] for k in ("P", "D", "MU"))
    pid = HexaSitlPID(kp, 0.0, kd, tf=kd * mu, spw=0.0, spp=0.5)
    # the angle loop closes through C_r: F = C_y + 4·C_r·Ts/(1 − z⁻¹)
    angle = hexa_sitl_loop(params, "roll", "angle")
    w = np.linspace(1.0, 100.0, 30)
    integ = (1 / 60) / (1 - np.exp(-1j * w / 60))
    np.testing.assert_allclose(angle.from_r(w), 4.0 * pid.reference_response(w), rtol=1e-9)
    np.testing.assert_allclose(
        angle.from_y(w),
        pid.feedback_response(w) + 4.0 * pid.reference_response(w) * integ,
        rtol=1e-9,
    )
    # the indirect fit through the two polynomials recovers a known plant (with a quarter
    # of the other tests' sensor noise: with the reference's share of P and D halved and
    # none, R − F·T is a difference of closer terms, and the fed-back noise weighs more)
    c_y, c_r = pid_polys(10.0, 5.0, 2.0, 0.02, TS, 0.5, 0.0)
    loop = KnownLoop(*c_r, *c_y, TS, "weighted PID")
    est, val = (_fly_weighted(n, s, c_r, c_y, loop, 0.005) for n, s in ((12000, 1), (4000, 2)))
    mag, ph = _error(est, val, "indirect")
    assert mag < 1.0 and ph < 5.0, (mag, ph)
    # the same records read through the unweighted PID give another plant
    wrong = KnownLoop(*c_y, *c_y, TS, "unweighted PID")
    mag_w, _ = _error(replace(est, loop=wrong), replace(val, loop=wrong), "indirect")
    assert mag_w > 10.0, mag_w
