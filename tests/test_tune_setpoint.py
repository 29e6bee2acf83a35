"""Set-point weights chosen after the poles (hexagcs.tune.setpoint): on hexa-sitl's pitch
model (a slow unstable pole; the design's step overshoots about 20 % as the vehicle's
PID flies it) the weights bring the predicted step to the target, the closed-loop poles
and the loop's margins unchanged; the vehicle flies the step the prediction says."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from hexagcs.autopilots import profile_by_key
from hexagcs.autopilots.hexa_sitl.controller import onboard_controller
from hexagcs.autopilots.loops import loop_model
from hexagcs.tune.autotune import step_from_record
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.design import result_of
from hexagcs.tune.dominant_poles import design, weighted
from hexagcs.tune.plant import Plant
from hexagcs.tune.setpoint import (
    SetpointTarget,
    choose_weights,
    setpoint_target,
    with_setpoint_weights,
)

# hexa-sitl's pitch rate as `hexagcs autotune missions/thesis_sim.toml` identified it
# (tests/test_tune_predicted.py): a pole at +0.29 rad/s
PITCH = Plant((1.517789766800721,), (1.0, 4.445147644137253, -1.382194721144039), 0.012669)
LAM = complex(-2.1, 2.1424)
TARGET = SetpointTarget(("spp", "spw"), 5.0)


@functools.cache
def _tune():
    loop = OnboardLoop()
    d = design(PITCH, LAM, 3.0)
    return result_of("pitch", d, loop), loop


def test_the_weighted_design_keeps_every_pole_and_moves_the_zeros():
    d = design(PITCH, LAM, 3.0)
    same = weighted(d)
    np.testing.assert_allclose(same.cl_num, d.cl_num, rtol=1e-12)
    w = weighted(d, spp=0.6, spw=0.0)
    np.testing.assert_allclose(w.cl_den, d.cl_den)
    np.testing.assert_allclose(np.sort_complex(w.poles), np.sort_complex(d.poles))
    # the reference sees KI + 0.6·KP·s: one zero at −KI/(0.6·KP), none from the derivative
    assert w.zeros.size == d.zeros.size - 1
    assert w.zeros.real.min() == pytest.approx(-d.ki / (0.6 * d.kp), rel=1e-9)


def test_the_weights_bring_the_step_to_the_target_without_moving_the_poles():
    tu, loop = _tune()
    before_os = tu.flown["overshoot_pct"]
    before_rise = tu.flown["rise_s"]
    poles = np.sort_complex(tu.design.poles)
    margins = dict(tu.margins)
    assert before_os > 15.0  # what hexa-sitl's PID flies on the error alone
    out = with_setpoint_weights(tu, loop, TARGET)
    sp = out.setpoint
    assert sp["reached"] and sp["unweighted_overshoot_pct"] == pytest.approx(before_os)
    assert out.flown["overshoot_pct"] <= 5.0 + 0.5
    assert sp["overshoot_pct"] == pytest.approx(out.flown["overshoot_pct"], abs=1e-6)
    w = sp["weights"]
    assert set(w) == {"spp", "spw"} and min(w.values()) < 1.0
    # the vehicle's parameters say them; the controller that flies them too
    assert out.params["ATC_RAT_PIT_SPP"] == w["spp"] and out.params["ATC_RAT_PIT_SPW"] == w["spw"]
    assert (out.controller.spp, out.controller.spw) == (w["spp"], w["spw"])
    # poles and the loop the measurement sees are the design's
    np.testing.assert_allclose(np.sort_complex(out.design.poles), poles)
    assert out.margins["flown_pm_deg"] == pytest.approx(margins["flown_pm_deg"], abs=1e-9)
    assert out.margins["pm_deg"] == pytest.approx(margins["pm_deg"], abs=1e-9)
    # the price is a slower rise, the least of the weights that keep the target
    assert out.flown["rise_s"] > before_rise
    assert "instead of" in sp["why"] and "fastest rise" in sp["why"]


def test_the_choice_is_the_fastest_that_keeps_the_target():
    tu, loop = _tune()
    choice = choose_weights(tu.design, onboard_controller(tu.kp, tu.ki, tu.kd, loop), PITCH,
                            loop, TARGET)  # fmt: skip
    model = loop_model("hexa_sitl")
    base = onboard_controller(tu.kp, tu.ki, tu.kd, loop)
    from hexagcs.tune.analysis import step_horizon, step_metrics
    from hexagcs.tune.controllers.base import simulate_step

    def fly(spp, spw):
        t, y, _ = simulate_step(PITCH, model.weighted(base, {"spp": spp, "spw": spw}), loop.step,
                                step_horizon(tu.design), loop.sim_rate_hz)  # fmt: skip
        return step_metrics(t, y / loop.step, 1.0)

    # every weight pair a little nearer 1 overshoots more than the target, or rises no faster
    b, c = choice.weights["spp"], choice.weights["spw"]
    for nb, nc in ((min(b + 0.1, 1.0), c), (b, min(c + 0.25, 1.0))):
        if (nb, nc) == (b, c):
            continue
        m = fly(nb, nc)
        assert m.overshoot_pct > 5.0 or m.rise_s >= choice.rise_s * 0.98, (nb, nc, m)


def test_a_step_that_keeps_the_target_keeps_its_weights():
    tu, loop = _tune()
    loose = SetpointTarget(("spp", "spw"), 50.0)
    out = with_setpoint_weights(tu, loop, loose)
    assert out.setpoint["weights"] == {"spp": 1.0, "spw": 1.0}
    assert "kept at 1" in out.setpoint["why"]


def test_only_hexa_sitl_says_it_has_weights():
    assert setpoint_target(profile_by_key("hexa_sitl")) == SetpointTarget(("spp", "spw"), 5.0, 0.6)
    for key in ("arducopter", "px4"):
        assert profile_by_key(key).setpoint_weights == ()
        assert setpoint_target(profile_by_key(key)) is None


def test_the_vehicle_flies_the_weighted_step_it_was_predicted():
    """A 20°/s pitch-rate step on hexa-sitl (its own flight software and physics, System ID
    mode's rate-only step) with the gains designed on its identified pitch model and the
    weights chosen for them, against the step the verification's prediction gives."""
    from sitl.headless import Scenario, run_scenario

    tu, loop = _tune()
    out = with_setpoint_weights(tu, loop, TARGET)
    profile = profile_by_key("hexa_sitl")
    rec = loop_model("hexa_sitl").verification_step(PITCH, out.controller, {}, "pitch",
                                                    math.radians(20), 1.5)  # fmt: skip
    predicted = step_from_record(rec["t"], rec["y"], rec["ref"])

    def exc(t):
        return np.where((t >= 1.0) & (t < 2.5), math.radians(20), 0.0), np.full(len(t), 8)

    def flown(params):
        res = run_scenario(Scenario(duration=3.0, start_altitude=10, excitation=exc,
                                    params={"SIM_SENS_NOISE": 0, **params}, rate_only=True))  # fmt: skip
        sel = res.t >= 0.9
        return step_from_record(res.t[sel], res["q"][sel], res["q_des"][sel])

    weighted_flight = flown(out.params)
    unweighted = flown({**out.params, "ATC_RAT_PIT_SPP": 1.0, "ATC_RAT_PIT_SPW": 1.0})
    assert abs(weighted_flight["overshoot_pct"] - predicted["overshoot_pct"]) < 3.0, (
        weighted_flight, predicted)  # fmt: skip
    assert weighted_flight["rise_s"] == pytest.approx(predicted["rise_s"], rel=0.15)
    assert weighted_flight["overshoot_pct"] < unweighted["overshoot_pct"] - 8.0
    assert profile.setpoint_overshoot_pct == 5.0


def test_weights_cost_at_most_half_again_the_rise():
    # no overshoot at all would take the rise from 154 ms to over 400: the weights stop at
    # 1.5 times it, with the least overshoot there, and say the target was not reached
    from hexagcs.tune.setpoint import RISE_MAX_RATIO

    tu, loop = _tune()
    choice = choose_weights(tu.design, onboard_controller(tu.kp, tu.ki, tu.kd, loop), PITCH,
                            loop, SetpointTarget(("spp", "spw"), 0.0))  # fmt: skip
    assert not choice.reached and "overshoot least" in choice.why
    assert choice.rise_s <= RISE_MAX_RATIO * choice.unweighted_rise_s * 1.02
    assert choice.overshoot_pct < choice.unweighted_overshoot_pct - 10.0
