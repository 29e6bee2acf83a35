"""Discrete rate-controller models of hexa-sitl, ArduPilot's AC_PID and PX4's RateControl,
against independent computations."""

import math

import control
import numpy as np
import pytest
import scipy.signal

from hexagcs.autopilots.arducopter import controller as ardupilot
from hexagcs.autopilots.loops import controller_for, design_plant
from hexagcs.autopilots.px4 import controller as px4
from hexagcs.tune.controllers import replay, simulate_step
from hexagcs.tune.controllers.base import first_order_lowpass_alpha
from hexagcs.tune.plant import Plant

PLANT = Plant((60.0,), (0.03, 1.03, 0.5))  # normalised output → rad/s, a hexa's roll
RNG = np.random.default_rng(12)


def _lowpass(x, alpha):
    """First-order low-pass started on its first input (AC_PID's filter reset)."""
    y, _ = scipy.signal.lfilter([alpha], [1.0, alpha - 1.0], x, zi=[(1 - alpha) * x[0]])
    return y


def test_acpid_matches_a_vectorised_reference():
    gains = ardupilot.ACPIDGains(
        0.2, 0.5, 0.01, ff=0.1, imax=10.0, fltt_hz=20, flte_hz=10, fltd_hz=40
    )
    pid = ardupilot.ACPID(gains, out_max=100.0)
    ts = 1 / 400
    r = np.cumsum(RNG.normal(0, 0.05, 400))
    y = np.cumsum(RNG.normal(0, 0.05, 400))
    # AC_PID's chain written as whole-signal filters: target → error → derivative.
    rt = _lowpass(r, ts / (ts + 1 / (2 * math.pi * 20)))
    ef = _lowpass(rt - y, ts / (ts + 1 / (2 * math.pi * 10)))
    raw = np.concatenate([[0.0], np.diff(ef) / ts])
    ad = ts / (ts + 1 / (2 * math.pi * 40))
    df, _ = scipy.signal.lfilter([ad], [1.0, ad - 1.0], raw, zi=[0.0])
    expected = 0.2 * ef + np.cumsum(0.5 * ef * ts) + 0.01 * df + 0.1 * rt
    assert replay(pid, r, y) == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_acpid_by_hand_two_samples():
    gains = ardupilot.ACPIDGains(0.1, 2.0, 0.004, ff=0.0, imax=0.5, fltt_hz=0, flte_hz=0, fltd_hz=0)
    pid = ardupilot.ACPID(gains)
    pid.reset()
    u0 = pid.update(1.0, 0.0)  # filters load: e = 1, D = 0, I = 2·1·0.0025
    assert u0 == pytest.approx(0.1 + 0.005)
    u1 = pid.update(1.0, 0.5)  # e = 0.5, de/dt = −200/s, I = 0.005 + 0.0025
    assert u1 == pytest.approx(0.05 + 0.0075 + 0.004 * -200.0)


def test_acpid_integrator_limit_and_saturation():
    gains = ardupilot.ACPIDGains(0.0, 1.0, 0.0, imax=0.3, fltt_hz=0, flte_hz=0, fltd_hz=0)
    pid = ardupilot.ACPID(gains)
    out = replay(pid, np.full(2000, 1.0), np.zeros(2000))
    assert out[-1] == pytest.approx(0.3) and np.max(out) == pytest.approx(0.3)
    # Saturated (P alone drives the output past ±1): the integrator may only shrink.
    pid = ardupilot.ACPID(ardupilot.ACPIDGains(2.0, 1.0, 0.0, imax=0.5, fltt_hz=0, flte_hz=0))
    replay(pid, np.full(200, 1.0), np.zeros(200))
    assert pid.terms()["I"] == pytest.approx(1.0 * 1 / 400)  # one sample before the limit
    pid.update(1.0, 1.2)  # error −0.2 shrinks it even while saturated
    assert pid.terms()["I"] < 1 / 400


@pytest.mark.parametrize("autopilot", ["hexa-sitl", "arducopter", "px4"])
def test_frequency_response_is_the_time_domain_controller(autopilot):
    """Steady sinusoids through update() have the gain and phase of the responses."""
    ctl = controller_for(autopilot, 0.3, 1.5, 0.006, "roll", out_max=1e9, imax=1e9, flte_hz=8.0)
    n, k = 4000, 36  # whole periods over the record and over its second half
    t = np.arange(n) * ctl.ts
    w = 2 * math.pi * k / (n * ctl.ts)
    probe = 0.01 * np.sin(w * t)  # small: PX4 weakens integration on large errors
    for name, r, y, resp in (
        ("feedback", np.zeros(n), -probe, ctl.feedback_response([w])[0]),
        ("reference", probe, np.zeros(n), ctl.reference_response([w])[0]),
    ):
        u = replay(ctl, r, y)
        # Fourier coefficient over the second half (start-up gone, integrator bounded)
        half = slice(n // 2, n)
        c = 2 * np.mean(u[half] * np.exp(-1j * w * t[half]))
        p = 2 * np.mean(probe[half] * np.exp(-1j * w * t[half]))
        assert c / p == pytest.approx(resp, rel=2e-3), name


def _continuous_closed_loop(c_ref, c_fb, plant):
    g = control.tf(plant.num, plant.den)
    return control.minreal(c_ref * g / (1 + c_fb * g), verbose=False)


def test_acpid_continuous_limit_matches_python_control():
    kp, ki, kd, fd = 0.2, 1.0, 0.004, 60.0
    gains = ardupilot.ACPIDGains(kp, ki, kd, imax=1e9, fltt_hz=0, flte_hz=0, fltd_hz=fd)
    pid = ardupilot.ACPID(gains, rate_hz=20000.0, out_max=1e9)
    t, y, _ = simulate_step(PLANT, pid, 0.01, 1.0, sim_rate_hz=20000.0)
    s = control.tf("s")
    c = kp + ki / s + kd * s / (s / (2 * math.pi * fd) + 1)
    ref = control.forced_response(_continuous_closed_loop(c, c, PLANT), t, np.full(t.size, 0.01))
    assert np.max(np.abs(y - ref.outputs)) < 0.01 * 0.01


def test_px4_continuous_limit_matches_python_control():
    kp, ki, kd, ff, fd = 0.2, 1.0, 0.004, 0.05, 60.0
    gains = px4.from_design(kp, ki, kd, ff=ff, int_lim=1e9, dgyro_cutoff_hz=fd)
    ctl = px4.PX4RateControl(gains, rate_hz=20000.0, out_max=1e9)
    t, y, _ = simulate_step(PLANT, ctl, 0.01, 1.0, sim_rate_hz=20000.0)
    s = control.tf("s")
    c_fb = kp + ki / s + kd * s / (s / (2 * math.pi * fd) + 1)  # D on the measurement only
    c_ref = kp + ki / s + ff
    ref = control.forced_response(
        _continuous_closed_loop(c_ref, c_fb, PLANT), t, np.full(t.size, 0.01)
    )
    assert np.max(np.abs(y - ref.outputs)) < 0.01 * 0.01


def test_px4_ideal_form_and_no_derivative_kick():
    g = px4.from_design(0.25, 1.0, 0.005)
    assert (g.k, g.p, g.k * g.i, g.k * g.d) == pytest.approx((0.25, 1.0, 1.0, 0.005))
    params = g.params("pitch")
    assert set(params) == {f"MC_PITCHRATE_{x}" for x in "KPIDF"} - {"MC_PITCHRATE_F"} | {
        "MC_PITCHRATE_FF",
        "MC_PR_INT_LIM",
    }
    ctl = px4.PX4RateControl(g)
    assert ctl.update(1.0, 0.0) == pytest.approx(0.25)  # P alone: D sees y, I is a sample late
    with pytest.raises(Exception, match="KP > 0"):
        px4.from_design(0.0, 1.0, 0.0)


def test_px4_integrator_limit_and_large_error_factor():
    ctl = px4.PX4RateControl(px4.PX4RateGains(1.0, 0.0, 2.0, 0.0, int_lim=0.2))
    replay(ctl, np.full(1000, 0.5), np.zeros(1000))
    assert ctl._integral == pytest.approx(0.2)
    ctl.reset()
    ctl.update(math.radians(400), 0.0)  # error at 400°/s: no integration at all
    ctl.update(math.radians(400), 0.0)
    assert ctl._integral == 0.0


def test_ardupilot_parameters_and_defaults():
    g = ardupilot.from_design(0.2, 0.3, 0.004, "yaw")
    assert g.flte_hz == 2.5 and g.fltt_hz == 20.0  # ArduCopter's yaw defaults kept
    p = g.params("yaw")
    assert p["ATC_RAT_YAW_P"] == 0.2 and p["ATC_RAT_YAW_IMAX"] == 0.5
    assert len(p) == 8
    back = ardupilot.gains_from_params(p, "yaw")
    assert back == g
    assert ardupilot.unmodelled({"ATC_RAT_RLL_SMAX": 50.0}, "roll") == ["ATC_RAT_RLL_SMAX = 50"]


def test_design_plant_puts_the_error_filter_in_series():
    yaw = design_plant("arducopter", PLANT, "yaw")
    tau = 1 / (2 * math.pi * 2.5)
    w = 3.0
    assert yaw(1j * w) == pytest.approx(PLANT(1j * w) / (1 + 1j * w * tau))
    assert design_plant("arducopter", PLANT, "roll") == PLANT  # FLTE 0 on roll
    assert design_plant("px4", PLANT, "yaw") == PLANT


def test_lowpass_alpha_is_ardupilots():
    assert first_order_lowpass_alpha(0.0, 0.0025) == 1.0
    assert first_order_lowpass_alpha(20.0, 0.0025) == pytest.approx(
        0.0025 / (0.0025 + 1 / (2 * math.pi * 20))
    )


def test_replay_rate_log_runs_each_record_on_the_previous_target():
    gains = ardupilot.ACPIDGains(0.2, 0.4, 0.003, ff=0.05)
    t = np.cumsum(np.where(np.arange(300) == 150, 0.0033, 0.0025))  # one slow loop
    r = np.radians(np.cumsum(RNG.normal(0, 2.0, 300)))
    y = np.radians(np.cumsum(RNG.normal(0, 2.0, 300)))
    out = ardupilot.replay_rate_log(gains, t, r, y, limit=np.zeros(300, dtype=bool))
    pid = ardupilot.ACPID(gains, out_max=math.inf)
    pid.update(r[0], y[0])
    expected = [pid.update(r[k - 1], y[k], dt=t[k] - t[k - 1]) for k in range(1, 300)]
    assert out == pytest.approx(expected, rel=1e-12, abs=1e-15)
    with pytest.raises(ValueError):
        ardupilot.replay_rate_log(gains, t[:1], r[:1], y[:1])


@pytest.mark.parametrize("autopilot", ["hexa-sitl", "arducopter", "px4"])
@pytest.mark.parametrize(
    "plant",
    [
        PLANT,
        Plant((60.0,), (0.03, 1.03, 0.5), 0.013),  # a delay of several fine steps
        Plant((0.5, 60.0), (0.03, 1.03, -0.5), 0.004),  # unstable, with a zero
        Plant((0.02, 1.0, 3.0), (0.02, 1.0, 2.0)),  # biproper: the direct feed-through
    ],
)
def test_period_at_once_flight_is_the_fine_step_reference(autopilot, plant):
    """The flight advanced a control period at a time is the one flown fine step by fine
    step, saturation, delay and a rate-dependent target included."""
    from hexagcs.tune.controllers.base import simulate_target, simulate_target_reference

    def target(k, y):
        return 0.5 if k < 40 else 0.5 - 0.2 * y  # an outer loop closing on the rate

    out = []
    for fly in (simulate_target, simulate_target_reference):
        ctl = controller_for(autopilot, 0.3, 1.5, 0.006, "roll", imax=0.3, flte_hz=8.0)
        out.append(fly(plant, ctl, target, 0.7, 1000.0))
    for a, b in zip(*out, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)


def test_a_diverging_flight_ends_where_the_reference_ends():
    from hexagcs.tune.controllers.base import simulate_target, simulate_target_reference

    wild = Plant((5.0,), (1.0, -40.0))  # a pole at +40 rad/s that no small gain holds
    out = []
    for fly in (simulate_target, simulate_target_reference):
        ctl = controller_for("px4", 0.01, 0.0, 0.0, "roll", out_max=1e30, imax=1e9)
        out.append(fly(wild, ctl, lambda _k, _y: 1.0, 2.0))
    t, y, u = out[0]
    assert np.isnan(y[-1]) and not np.isnan(y[0])
    np.testing.assert_array_equal(np.isnan(y), np.isnan(out[1][1]))
    ok = ~np.isnan(y)
    np.testing.assert_allclose(y[ok], out[1][1][ok], rtol=1e-6)
