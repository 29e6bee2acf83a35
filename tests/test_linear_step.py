"""The verification's rate step sized to stay linear, and the set-point weights chosen on
it as it flies (hexagcs.tune.linear_step, hexagcs.tune.setpoint): on the yaw of hexa-sitl
with four times the inertia a 20°/s step holds the output at its limit and the integral
at IMAX, so no step stays linear, and the weights are chosen on the smallest step flown
with both limits; on the calm vehicle's pitch the standard step is linear and the choice
is the linear loop's."""

from __future__ import annotations

import copy
import functools
import math
from types import SimpleNamespace

import pytest

from hexagcs.autopilots.hexa_sitl.controller import onboard_controller
from hexagcs.autopilots.loops import loop_model
from hexagcs.tune.analysis import step_horizon
from hexagcs.tune.autotune import step_from_record
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.design import result_of
from hexagcs.tune.dominant_poles import design
from hexagcs.tune.linear_step import (
    STEP_GRID_DEG_S,
    agrees,
    linear_step_deg_s,
    step_figures,
    unlimited,
    with_limits,
)
from hexagcs.tune.plant import Plant
from hexagcs.tune.setpoint import SetpointTarget, choose_weights, with_setpoint_weights
from hexagcs.tune.steps import step_length_s, verification_rates

# hexa-sitl's yaw rate with SIM_IZZ ×4 and SIM_MOT_IP ×3 as `hexagcs autotune` identified
# it in the envelope benchmark (arx(2,1,1)); the pole pair autotune chose there and its
# gains (KP 926 %/(rad/s), KI 494, KD 545)
YAW_HEAVY = Plant(
    (4.316982936813929e-05, 0.004333908096100958),
    (1.0, 1.171439718658192, -0.01582476282805064),
    0.0016664999966663867,
)
YAW_LAM = complex(-0.7, 0.714)
# hexa-sitl's pitch rate as the calm vehicle's campaign identified it (test_tune_setpoint)
PITCH = Plant((1.517789766800721,), (1.0, 4.445147644137253, -1.382194721144039), 0.012669)
PITCH_LAM = complex(-2.1, 2.1424)
SHARE = 0.6


@functools.cache
def _tune(axis: str):
    loop = OnboardLoop()
    plant, lam = (YAW_HEAVY, YAW_LAM) if axis == "yaw" else (PITCH, PITCH_LAM)
    return result_of(axis, design(plant, lam, 3.0), loop), loop, plant


def _verification(plant, tu, ctl, rate_deg_s: float) -> dict[str, float]:
    """The verification's step as the vehicle's System ID mode flies it, against
    ``plant``, with the controller's own limits (what autotune predicts)."""
    hold = step_length_s(tu.closed_loop, 1.5)
    rec = loop_model("hexa_sitl").verification_step(
        plant, ctl, {}, tu.axis, math.radians(rate_deg_s), hold
    )
    return step_from_record(rec["t"], rec["y"], rec["ref"], amplitude=math.radians(rate_deg_s))


def test_limits_are_copied_not_changed():
    tu, loop, _ = _tune("pitch")
    ctl = onboard_controller(tu.kp, tu.ki, tu.kd, loop)
    low = with_limits(ctl, 12.0, 3.0)
    free = unlimited(ctl)
    assert (low.out_max, low.imax) == (12.0, 3.0)
    assert math.isinf(free.out_max) and math.isinf(free.imax)
    assert (ctl.out_max, ctl.imax) == (loop.out_max, loop.imax)
    assert agrees((10.0, 0.2), (10.9, 0.209)) and not agrees((10.0, 0.2), (11.1, 0.2))
    assert not agrees((10.0, 0.2), (10.0, 0.22)) and not agrees((math.inf, 0.2), (1.0, 0.2))


def test_the_calm_pitch_keeps_the_standard_step_and_the_linear_choice():
    tu, loop, plant = _tune("pitch")
    rate, linear = linear_step_deg_s(
        plant, tu.controller, step_horizon(tu.design), SHARE, loop.sim_rate_hz
    )
    assert (rate, linear) == (20.0, True)
    old = choose_weights(tu.design, tu.controller, plant, loop, SetpointTarget(("spp", "spw"), 5.0))
    new = choose_weights(
        tu.design, tu.controller, plant, loop, SetpointTarget(("spp", "spw"), 5.0, SHARE)
    )
    assert new.weights == old.weights and new.reached
    assert (new.step_deg_s, new.linear) == (20.0, True)
    assert new.as_dict()["step_deg_s"] == 20.0 and "linear there" in new.why


def test_no_step_of_the_heavy_yaw_stays_linear():
    tu, loop, plant = _tune("yaw")
    assert tu.kp == pytest.approx(926.5, rel=1e-3)
    # the step's peak and rise come within 3 s (the linear step rises in 0.54 s)
    lin = step_figures(plant, unlimited(tu.controller), 1.0, 3.0, loop.sim_rate_hz)[:2]
    held = with_limits(tu.controller, SHARE * loop.out_max)
    got = step_figures(plant, held, math.radians(20.0), 3.0, loop.sim_rate_hz)[:2]
    assert got[1] > 2.0 * lin[1]  # held at the limit, the 20°/s step rises over twice slower
    assert linear_step_deg_s(plant, tu.controller, 3.0, SHARE, loop.sim_rate_hz) == (
        STEP_GRID_DEG_S[-1],
        False,
    )


def test_the_heavy_yaw_weights_are_chosen_on_the_step_the_vehicle_can_fly():
    """The weights chosen on the linear loop's 20°/s step (SPP 0.95) leave a step the
    vehicle, delivering 60 % of the output limit, never brings to 90 % of its target
    within the verification's hold; those chosen on the 5°/s step keep the target within
    1.5 times the unweighted rise, are the step autotune predicts for the verification
    (the controller's own limits), and that step is within 5 points and 20 % of the rise
    of the one flown with the vehicle's 60 %."""
    tu, loop, plant = _tune("yaw")
    model = loop_model("hexa_sitl")
    # the weights autotune chose for these gains on the 20°/s step in that run
    old = {"spp": 0.95, "spw": 1.0}
    on_vehicle = with_limits(model.weighted(tu.controller, old), SHARE * loop.out_max)
    assert not math.isfinite(_verification(plant, tu, on_vehicle, 20.0).get("rise_s", math.inf))

    # as autotune gives them to the axis: its controller and closed loop with the weights
    out = with_setpoint_weights(copy.deepcopy(tu), loop, SetpointTarget(("spp", "spw"), 5.0, SHARE))
    new = out.setpoint
    assert (new["step_deg_s"], new["linear_step"]) == (5.0, False)
    assert new["reached"] and new["overshoot_pct"] <= 5.5
    assert new["rise_s"] <= 1.5 * new["unweighted_rise_s"] * 1.02
    assert "no step of the verification's sizes stays linear" in new["why"]
    ctl = out.controller
    predicted = _verification(plant, out, ctl, 5.0)
    assert predicted["overshoot_pct"] == pytest.approx(new["overshoot_pct"], abs=1.0)
    assert predicted["rise_s"] == pytest.approx(new["rise_s"], rel=0.05)
    flown = _verification(plant, out, with_limits(ctl, SHARE * loop.out_max), 5.0)
    assert math.isfinite(flown["rise_s"]) and flown["overshoot_pct"] <= 6.0
    assert abs(predicted["overshoot_pct"] - flown["overshoot_pct"]) <= 5.0
    assert predicted["rise_s"] == pytest.approx(flown["rise_s"], rel=0.2)


# hexa-sitl's yaw with 30 % more mass as `hexagcs autotune` identified it in the envelope
# benchmark (fd(3,1), an unstable pole at 3.3 rad/s), the reduction its poles were placed
# on and the pole pair: fd(3,1) flies the design's step at 994 %, the reduction at 17 %,
# the vehicle flew the weights chosen on fd(3,1) (SPP 0.8, SPW 0.25) at 16.7 % where the
# reduction predicted 15.5 %
YAW_MASS = Plant(
    (0.06665557598395491, -0.1650763882435998),
    (1.0, 2.820244183891585, -15.528584806026839, -0.3399671287318254),
    0.016063799158431428,
)
YAW_MASS_RED = Plant(
    (1813.870796522379,), (28607.83073205686, 159752.5915299713, 1.0), 0.0172808492075668
)


def test_weights_are_chosen_on_the_reduction_where_the_model_is_wild():
    loop = OnboardLoop()
    tu = result_of("yaw", design(YAW_MASS_RED, complex(-2.1, 2.1424), 3.0), loop, plant=YAW_MASS)
    assert tu.kp == pytest.approx(527.9, rel=0.01)
    tu.reduction = {"plant": YAW_MASS_RED.to_dict()}
    out = with_setpoint_weights(tu, loop, SetpointTarget(("spp", "spw"), 5.0, SHARE))
    sp = out.setpoint
    assert "chosen on the reduction" in sp["why"]
    assert sp["unweighted_overshoot_pct"] < 30.0 and sp["overshoot_pct"] < 8.0
    assert sp["weights"] != {"spp": 0.8, "spw": 0.25}


def test_each_axis_is_verified_on_the_step_its_weights_were_chosen_on():
    tunes = {
        "roll": SimpleNamespace(setpoint={"step_deg_s": 20.0}),
        "yaw": SimpleNamespace(setpoint={"step_deg_s": 5.0}),
        "pitch": SimpleNamespace(setpoint={}),
        "other": SimpleNamespace(),
    }
    assert verification_rates(tunes) == {"roll": 20.0, "yaw": 5.0}
