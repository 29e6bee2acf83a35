"""Angle-loop design around a closed rate loop: known plants, delay, margins, and hexa-sitl."""

import math

import control
import numpy as np
import pytest

from hexagcs.tune.angle import (
    AngleLoopForm,
    design_angle_loop,
    discrete_rate_loop,
    evaluate_angle_gain,
    output_per_rad,
)
from hexagcs.tune.checks import Thresholds


def _zeta(overshoot_pct: float) -> float:
    """Damping of a second-order system with this step overshoot."""
    ln = math.log(overshoot_pct / 100.0)
    return -ln / math.sqrt(math.pi**2 + ln**2)


def test_first_order_rate_loop_gives_the_second_order_answer():
    # T = ωb/(s + ωb): φ/φc = Pωb/(s² + ωb s + Pωb), so 5 % overshoot at P = ωb/(4ζ²).
    # A fast loop rate makes the sampled cascade the continuous one.
    wb = 20.0
    d = design_angle_loop(
        control.tf([wb], [1.0, wb]), AngleLoopForm(rate_hz=2000.0), overshoot_max_pct=5.0
    )
    assert d.p == pytest.approx(wb / (4 * _zeta(5.0) ** 2), rel=0.02)
    assert d.step.overshoot_pct == pytest.approx(5.0, abs=0.1)
    assert d.bound == "overshoot"
    # crossover of Pωb/(s(s + ωb)) where |L| = 1
    wc = math.sqrt((-(wb**2) + math.sqrt(wb**4 + 4 * (d.p * wb) ** 2)) / 2)
    assert d.crossover == pytest.approx(wc, rel=0.01)
    assert d.rate_bandwidth == pytest.approx(wb, rel=0.02)
    # without shaping the rate target jumps to P·Δφ at the step
    assert d.rate_needed(0.2) == pytest.approx(0.2 * d.p, rel=1e-6)


def test_a_delay_lowers_the_gain_and_the_margins_hold():
    wb = 20.0
    t_rate = control.tf([wb], [1.0, wb])
    form = AngleLoopForm(rate_hz=400.0)
    th = Thresholds()
    plain = design_angle_loop(t_rate, form)
    delayed = design_angle_loop(t_rate, form, delay=0.03)
    assert delayed.p < 0.9 * plain.p
    for d in (plain, delayed):
        assert d.step.overshoot_pct <= 4.0 + 1e-6
        assert d.margins.pm_deg >= th.pm_min_deg
        assert d.margins.gm_db >= th.gm_min_db
    # a gain well above the design breaks the rule it was bounded by
    over = evaluate_angle_gain(2.0 * delayed.p, discrete_rate_loop(t_rate, form.ts, 0.03), form)
    assert over.step.overshoot_pct > 4.0


def test_margins_bound_the_gain_on_a_resonant_rate_loop():
    # A lightly damped rate loop (ζ = 0.2): its resonance takes the angle loop's gain
    # margin to the 6 dB limit before the step overshoots 4 %, so the margins, not the
    # overshoot, must stop P.
    t_rate = control.tf([400.0], [1.0, 8.0, 400.0])
    form = AngleLoopForm(rate_hz=500.0)
    d = design_angle_loop(t_rate, form)
    assert d.bound == "margins"
    assert d.margins.gm_db == pytest.approx(Thresholds().gm_min_db, abs=0.05)
    overshoot_only = design_angle_loop(t_rate, form, thresholds=Thresholds(0.0, 0.5))
    assert overshoot_only.bound == "overshoot"
    assert d.p < 0.95 * overshoot_only.p
    assert d.step.overshoot_pct < 4.0


def test_shaping_and_feedforward_change_the_rate_the_step_needs():
    wb = 20.0
    t_rate = discrete_rate_loop(control.tf([wb], [1.0, wb]), 1 / 400)
    plain = evaluate_angle_gain(8.0, t_rate, AngleLoopForm(400.0))
    shaped = evaluate_angle_gain(8.0, t_rate, AngleLoopForm(400.0, input_tc=0.2))
    fed = evaluate_angle_gain(8.0, t_rate, AngleLoopForm(400.0, input_tc=0.2, feedforward=True))
    # the lag spreads the jump P·Δφ over the time constant: far less rate and acceleration
    assert shaped.rate_per_rad < 0.5 * plain.rate_per_rad
    assert shaped.accel_per_rad < 0.05 * plain.accel_per_rad
    assert shaped.step.rise_s > plain.step.rise_s
    # the feed-forward adds the shaped command's rate back, and the angle follows sooner
    assert shaped.rate_per_rad < fed.rate_per_rad < plain.rate_per_rad
    assert fed.step.rise_s < shaped.step.rise_s


def test_bad_rate_loops_and_forms_are_refused():
    # P/(s(s − 1)) has no stabilising P
    with pytest.raises(ValueError, match="no angle P"):
        design_angle_loop(control.tf([1.0], [1.0, -1.0]), AngleLoopForm(100.0))
    with pytest.raises(ValueError, match="loop period"):
        design_angle_loop(control.tf([0.5], [1.0, -0.5], 0.01), AngleLoopForm(60.0))
    with pytest.raises(ValueError, match="whole periods"):
        discrete_rate_loop(control.tf([0.5], [1.0, -0.5], 0.01), 0.01, delay=0.015)
    with pytest.raises(ValueError, match="loop rate"):
        AngleLoopForm(rate_hz=math.nan)
    # a discrete rate loop with a whole-period delay is accepted as given
    t = discrete_rate_loop(control.tf([0.5], [1.0, -0.5], 0.01), 0.01, delay=0.02)
    assert len(control.poles(t)) == 3


def _sitl_rate_loop(params, output=False):
    """hexa-sitl's closed roll-rate loop at its loop rate, T = C_r·G/(1 + C_y·G), from the
    exact linearisation and the vehicle's PID (4.3)–(4.5) with its set-point weight; with
    ``output`` also the loop from rate target to the PID's output, C_r/(1 + C_y·G)."""
    from sitl.model.linearize import hover_model

    ts = 1.0 / params["SCHED_LOOP_HZ"]
    kp, ki, kd = (params[f"ATC_RAT_RLL_{k}"] for k in ("P", "I", "D"))
    tf, spw = kd * params["ATC_RAT_RLL_MU"], params["ATC_RAT_RLL_SPW"]
    model = hover_model(params)
    g = discrete_rate_loop(model.tf("roll"), ts, model.delay)  # plant seen by the PID
    zi = 1 / control.tf([1.0, 0.0], [1.0], ts)
    pi = kp + ki * ts / (1 - zi)
    d = kd * (1 - zi) / (tf * (1 - zi) + ts)
    c_y, c_r = pi + d, pi + spw * d
    t_rate = control.minreal(c_r * control.feedback(g, c_y), verbose=False)
    if output:
        return t_rate, ts, control.minreal(c_r * control.feedback(1, c_y * g), verbose=False)
    return t_rate, ts


def test_designed_angle_step_flies_on_hexa_sitl():
    from sitl.flight.modes import STABILIZE
    from sitl.headless import Scenario, hover_stick, merged_params, run_scenario

    quiet = {"SIM_SENS_NOISE": 0}
    params = merged_params(quiet)
    t_rate, ts, u_rate = _sitl_rate_loop(params, output=True)
    form = AngleLoopForm(
        rate_hz=params["SCHED_LOOP_HZ"], rate_max=math.radians(params["ATC_RATE_MAX"])
    )
    d = design_angle_loop(t_rate, form)
    assert d.step.overshoot_pct <= 4.0 + 1e-6
    # A step within the linear range: the rate loop's D differentiates the error (set-point
    # weight 1, as §4.3 flew), so the target's jump P·Δφ gives a kick of KD·P·Δφ/(Tf + Ts)
    # that must stay below ATC_OUT_MAX, or the flown step is the saturated one.
    step = math.radians(1.0)
    kd, tf = params["ATC_RAT_RLL_D"], params["ATC_RAT_RLL_D"] * params["ATC_RAT_RLL_MU"]
    u_per_rad = output_per_rad(d.p, t_rate, form, u_rate)
    assert u_per_rad == pytest.approx(kd * d.p / (tf + ts), rel=0.05)  # the kick
    assert u_per_rad * step < params["ATC_OUT_MAX"] < u_per_rad * math.radians(10.0)
    assert d.rate_needed(step) < form.rate_max  # the step flies unlimited

    t_step, duration = 1.0, 5.0
    hover = hover_stick(params)

    def sticks(t):
        s = np.zeros((t.size, 4))
        s[:, 0] = np.where(t >= t_step, step / math.radians(params["ANGLE_MAX"]), 0.0)
        s[:, 3] = hover
        return s

    overrides = dict(quiet, ATC_ANG_RLL_P=d.p)
    r = run_scenario(
        Scenario(duration=duration, start_altitude=20, mode=STABILIZE, params=overrides,
                 sticks=sticks, seed=1)
    )  # fmt: skip
    on = r.t >= t_step
    base = float(np.mean(r["roll"][(r.t > t_step - 0.5) & ~on]))
    flown = (r["roll"][on] - base) / step
    from hexagcs.tune.analysis import step_metrics

    m = step_metrics(r.t[on] - t_step, flown, 1.0)
    assert m.overshoot_pct == pytest.approx(d.step.overshoot_pct, abs=2.0)
    assert m.overshoot_pct <= 5.0
    assert m.rise_s == pytest.approx(d.step.rise_s, rel=0.2)


def test_table_4_1_angle_gain_is_below_the_designed_one_on_hexa_sitl():
    # Table 4.1's empirical P_φ = 4 1/s is a safe, slower angle loop on the same vehicle:
    # it meets the rule, and the design puts the crossover higher.
    from sitl.headless import merged_params

    params = merged_params({})
    t_rate, _ = _sitl_rate_loop(params)
    form = AngleLoopForm(rate_hz=params["SCHED_LOOP_HZ"])
    table = evaluate_angle_gain(params["ATC_ANG_RLL_P"], t_rate, form)
    d = design_angle_loop(t_rate, form)
    assert params["ATC_ANG_RLL_P"] == 4.0
    assert table.step.overshoot_pct <= 4.0
    assert table.margins.gm_db > d.margins.gm_db >= Thresholds().gm_min_db - 0.05
    assert d.p > table.p and d.crossover > table.crossover
    assert d.step.rise_s < table.step.rise_s
