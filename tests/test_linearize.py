"""The hover linearisation against finite differences of the simulated model, and the
closed-form ground truth against the simulator's small-signal response."""

import numpy as np
import pytest

from sitl.core import SimCore
from sitl.fast import kernel
from sitl.flight.mixer import PWM_MID, PWM_PER_UNIT
from sitl.headless import merged_params
from sitl.model.linearize import hover_jacobians, hover_model
from sitl.model.plant import Plant


@pytest.fixture(scope="module", params=[0.0, 0.02])
def setup(request):
    p = merged_params({"SIM_SENS_NOISE": 0, "SIM_ESC_TAU": request.param})
    core = SimCore(p)
    return p, core, Plant.from_params(p)


def _full_derivative(core, p, xfull, u, with_esc):
    """The simulator's equations on the state of :func:`hover_jacobians`."""
    n = core.n_rotors
    x = xfull[: 12 + n]
    pwm = PWM_MID + PWM_PER_UNIT * (core.mixer @ u)
    vcmd = np.array([kernel.esc_volts(v, core.pp[11]) for v in pwm])
    volts = xfull[12 + n : 12 + 2 * n] if with_esc else vcmd
    out = np.zeros(12 + n)
    kernel.derivative(x, volts, 0.0, 0.0, 0.0, core.pp, core.geom, out, np.zeros(3))
    parts = [out]
    if with_esc:
        parts.append((vcmd - volts) / p["SIM_ESC_TAU"])
    wc = 2 * np.pi * p["INS_GYRO_FILTER"]
    lpf = xfull[-3:]
    parts.append(wc * (x[9:12] - lpf))
    return np.concatenate(parts)


def test_jacobians_match_finite_differences(setup):
    p, core, plant = setup
    a, b, c, trim, delay, names = hover_jacobians(plant, p)
    with_esc = plant.esc_tau > 0
    n = core.n_rotors
    x0 = np.zeros(a.shape[0])
    x0[2] = -10.0
    x0[12 : 12 + n] = trim.omega
    if with_esc:
        x0[12 + n : 12 + 2 * n] = trim.voltage
    u0 = np.array([0.0, 0.0, 0.0, trim.u_w])
    f0 = _full_derivative(core, p, x0, u0, with_esc)
    assert np.max(np.abs(f0)) < 1e-6  # the trim is an equilibrium
    a_fd = np.zeros_like(a)
    for j in range(a.shape[0]):
        h = 1e-6 * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        a_fd[:, j] = (
            _full_derivative(core, p, xp, u0, with_esc)
            - _full_derivative(core, p, xm, u0, with_esc)
        ) / (2 * h)
    b_fd = np.zeros_like(b)
    for j in range(4):
        up, um = u0.copy(), u0.copy()
        up[j] += 1e-3
        um[j] -= 1e-3
        b_fd[:, j] = (
            _full_derivative(core, p, x0, up, with_esc)
            - _full_derivative(core, p, x0, um, with_esc)
        ) / 2e-3
    np.testing.assert_allclose(a, a_fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(a)))
    np.testing.assert_allclose(b, b_fd, rtol=1e-4, atol=1e-6 * np.max(np.abs(b)))
    assert delay == pytest.approx(round(p["SIM_ESC_DELAY"] / core.dt) * core.dt)


def _measured_response(axis_code, rate, f_hz, params):
    """Up→p (or Uq→q, Ur→r) of the simulator at one frequency, from a small sine added
    to the controller output in closed loop: the DFT ratio of output to input."""
    from sitl.headless import Scenario, run_scenario

    amp = 2.0
    settle, periods = 4.0, 8
    dur = settle + periods / f_hz

    def exc(t):
        return amp * np.sin(2 * np.pi * f_hz * t) * (t > 0.5), np.full(len(t), axis_code)

    r = run_scenario(Scenario(duration=dur, start_altitude=20, excitation=exc, params=params))
    keep = r.t >= dur - periods / f_hz
    t = r.t[keep]
    u = r[{10: "up", 11: "uq", 12: "ur"}[axis_code]][keep]
    y = r[rate][keep]
    e = np.exp(-2j * np.pi * f_hz * t)
    return np.sum(y * e) / np.sum(u * e)


@pytest.mark.parametrize(
    "axis,code,rate", [("roll", 10, "p"), ("pitch", 11, "q"), ("yaw", 12, "r")]
)
def test_truth_matches_simulated_frequency_response(axis, code, rate):
    p = merged_params({"SIM_SENS_NOISE": 0})
    m = hover_model(p)
    ts = 1.0 / p["SCHED_LOOP_HZ"]
    for f in (1.0, 3.0):
        w = 2 * np.pi * f
        zoh = (1 - np.exp(-1j * w * ts)) / (1j * w * ts)  # the input is held between ticks
        truth = m.frequency_response(axis, [f])[0] * zoh
        meas = _measured_response(code, rate, f, p)
        assert 20 * np.log10(abs(meas) / abs(truth)) == pytest.approx(0.0, abs=0.5)
        assert np.degrees(np.angle(meas / truth)) == pytest.approx(0.0, abs=3.0)


def test_roll_truth_has_the_motor_pole():
    p = merged_params({"SIM_SENS_NOISE": 0})
    poles = np.abs(np.real(hover_model(p).tf("roll").poles()))
    # The motor time constant of Table 3.1 (≈ 0.23 s) is one of the poles.
    assert np.any(np.abs(poles - 4.35) < 0.1)


def test_truth_summary_is_json_and_matches_model():
    import json

    from sitl.model.linearize import truth_summary

    p = merged_params({})
    s = json.loads(json.dumps(truth_summary(p)))
    m = hover_model(p)
    for axis in ("roll", "pitch", "yaw"):
        num, den = np.array(s[axis]["num"]), np.array(s[axis]["den"])
        w = 2 * np.pi * 2.0
        resp = (
            np.polyval(num, 1j * w) / np.polyval(den, 1j * w) * np.exp(-1j * w * s[axis]["delay"])
        )
        assert resp == pytest.approx(m.frequency_response(axis, [2.0])[0], rel=1e-9)
