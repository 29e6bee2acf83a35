"""The angle stage of the tuning flow: the closed rate loop as it flies, the angle P designed
on it per autopilot, the verification step sized within the limits and flown in the angle
mode, the verdict."""

import math

import numpy as np
import pytest
import scipy.signal

from hexagcs.autopilots import PX4, ArduCopter, HexaSitl
from hexagcs.autopilots.loops import loop_model
from hexagcs.campaigns import manoeuvres as mv
from hexagcs.campaigns.limits import vehicle_problems
from hexagcs.campaigns.mission import parse_mission
from hexagcs.continuous import ContinuousModel
from hexagcs.tune.angle import AngleLoopForm
from hexagcs.tune.angle_stage import (
    OVERSHOOT_AGREE_PCT,
    AngleTarget,
    _measure,
    angle_mission,
    angle_stage,
    closed_rate_loop,
    controller_polys,
    design_axis,
    predicted_angle_step,
    stage_params,
    stage_summary,
    verdict,
)
from hexagcs.tune.autotune_report import angle_lines
from hexagcs.tune.checks import Thresholds
from hexagcs.tune.controllers.base import simulate_step
from hexagcs.tune.pipeline import AxisTune


def _controllers():
    """A rate controller of each autopilot with everything it keeps besides P, I and D."""
    yield loop_model("hexa_sitl").controller(12.0, 8.0, 1.5, "roll", rate_hz=60, tf=0.01)
    yield loop_model("arducopter").controller(
        0.12, 0.1, 0.004, "roll", rate_hz=400, ff=0.02, fltt_hz=20, flte_hz=10, fltd_hz=20
    )
    yield loop_model("px4").controller(0.15, 0.2, 0.003, "roll", rate_hz=250)


@pytest.mark.parametrize("ctl", list(_controllers()), ids=lambda c: c.autopilot)
def test_the_controllers_linear_form_replays_what_it_does(ctl):
    # u = (n_r·r − n_y·y)/d must give, sample for sample, what the controller's own update
    # gives on a signal well inside its limits.
    d, n_r, n_y = controller_polys(ctl)
    assert d[0] == 1.0
    rng = np.random.default_rng(1)
    r, y = 0.01 * rng.standard_normal(300), 0.01 * rng.standard_normal(300)
    r[0] = y[0] = 0.0
    ctl.reset(0.0, 0.0)
    ctl.update(0.0, 0.0)  # the period at rest simulate_target flies first
    flown = np.array([ctl.update(a, b) for a, b in zip(r, y, strict=True)])
    linear = scipy.signal.lfilter(n_r, d, r) - scipy.signal.lfilter(n_y, d, y)
    assert np.max(np.abs(flown - linear)) <= 1e-6 * np.max(np.abs(flown))


def _sitl_axis(params=None, kp=10.0, ki=0.0, kd=20.0, mu=0.001, spw=1.0):
    """hexa-sitl's roll from the exact linearisation with a rate PID as an AxisTune."""
    from sitl.headless import merged_params
    from sitl.model.linearize import hover_model

    params = merged_params({"SIM_SENS_NOISE": 0, **(params or {})})
    model = hover_model(params)
    g = model.tf("roll")
    plant = ContinuousModel(np.squeeze(g.num[0][0]), np.squeeze(g.den[0][0]), model.delay)
    ctl = loop_model("hexa_sitl").controller(
        kp, ki, kd, "roll", rate_hz=params["SCHED_LOOP_HZ"], tf=kd * mu, spw=spw,
        out_max=params["ATC_OUT_MAX"],
    )  # fmt: skip
    tu = AxisTune(axis="roll", plant=plant.to_dict(), params=ctl.params("roll"), controller=ctl)
    return tu, plant, ctl, params


def test_closed_rate_loop_steps_as_the_controller_flies_against_the_plant():
    _, plant, ctl, _ = _sitl_axis(ki=5.0)
    t_rate, u_rate = closed_rate_loop(plant, ctl)
    t, y, u = simulate_step(plant, ctl, 0.01, 1.5)
    from hexagcs.tune.angle import _step

    k = np.arange(int(1.5 / ctl.ts))
    model_y = 0.01 * _step(t_rate, k.size)
    flown_y = np.interp(k * ctl.ts, t, y)
    # the simulation rounds the delay to its fine steps: within a percent of the step
    assert np.max(np.abs(model_y - flown_y)) < 0.01 * 0.01
    # the output model: its first sample is the controller's kick on the step
    ctl.reset(0.0, 0.0)
    ctl.update(0.0, 0.0)
    assert 0.01 * _step(u_rate, 1)[0] == pytest.approx(ctl.update(0.01, 0.0), rel=1e-6)
    lagged, _ = closed_rate_loop(plant, ctl, lag=1)
    assert np.allclose(_step(lagged, k.size)[1:], _step(t_rate, k.size)[:-1], atol=1e-9)


@pytest.fixture(scope="module")
def sitl_roll():
    """Table 4.1's roll rate loop on hexa-sitl and its angle stage."""
    tu, plant, ctl, params = _sitl_axis()
    return tu, params, design_axis(tu, HexaSitl(), params)


def test_hexa_sitl_angle_p_meets_the_rule_and_the_simulated_step_is_the_designed_one(sitl_roll):
    tu, params, a = sitl_roll
    ctl = tu.controller
    d = a.design
    assert a.param == "ATC_ANG_RLL_P" and a.previous == 4.0 and not a.refused
    assert a.trust == {}  # designed on the model identification chose: nothing to compare
    assert d.step.overshoot_pct <= 4.0 + 1e-6 and d.bound in ("overshoot", "margins")
    assert d.margins.pm_deg >= Thresholds().pm_min_deg and d.margins.gm_db >= 6.0 - 0.05
    # Table 4.1's P 4 is a slower loop on the same rate loop
    assert d.p > 4.0
    # with hexa-sitl's D on the error a 5° step kicks the output past ATC_OUT_MAX: the
    # verification's step is sized within the linear range
    assert a.limits["output"] < 5.0 and a.step_deg == pytest.approx(a.limits["output"], abs=0.01)
    # the verification step simulated (limits, the vehicle's PID) is the linear design's
    assert a.predicted["overshoot_pct"] == pytest.approx(d.step.overshoot_pct, abs=0.5)
    assert a.predicted["rise_s"] == pytest.approx(d.step.rise_s, rel=0.05)
    assert stage_params({"roll": a}) == {"ATC_ANG_RLL_P": round(d.p, 3)}
    # the whole stage skips yaw (flown on its rate) and untuned axes
    yaw = AxisTune(axis="yaw", params={"ATC_RAT_YAW_P": 1.0}, controller=ctl)
    assert set(angle_stage({"roll": tu, "yaw": yaw, "pitch": AxisTune("pitch")},
                           HexaSitl(), params)) == {"roll"}  # fmt: skip


def test_a_small_output_limit_shrinks_the_step_and_says_what_to_raise():
    tu, _, _, params = _sitl_axis({"ATC_OUT_MAX": 5.0})
    a = design_axis(tu, HexaSitl(), params)
    assert a.step_deg == 0.5 and a.limits["output"] < 0.5
    assert any("output past its limit" in w and "set-point weight" in w for w in a.warnings)


def test_an_axis_without_a_rate_design_is_refused_in_words():
    a = design_axis(AxisTune(axis="roll", params={"x": 1.0}), HexaSitl(), {"ATC_ANG_RLL_P": 4.0})
    assert a.design is None and "rate stage refused" in a.refused and a.params == {}
    assert stage_summary({"roll": a})["roll"]["refused"] == a.refused
    assert "rate stage refused" in "\n".join(angle_lines(stage_summary({"roll": a})))


def test_each_autopilot_says_how_its_angle_loop_runs():
    ac = ArduCopter().angle_loop_form({"ATC_INPUT_TC": 0.2, "ATC_RATE_R_MAX": 0.0}, "roll", 400)
    assert (ac.input_tc, ac.feedforward, ac.rate_max) == (0.2, True, math.inf)
    assert (ac.p_min, ac.p_max) == (3.0, 12.0)
    off = ArduCopter().angle_loop_form({"ATC_RATE_FF_ENAB": 0.0}, "pitch", 400)
    assert off.input_tc == 0.0 and not off.feedforward
    assert ArduCopter().angle_accel_max({"ATC_ACCEL_R_MAX": 72000.0}, "roll") == pytest.approx(
        math.radians(720.0)
    )
    assert ArduCopter().angle_accel_max({"ATC_RATE_FF_ENAB": 0.0}, "roll") == 0.0
    assert ArduCopter().angle_loop_lag == 1 and ArduCopter().pilot_angle_mode == "STABILIZE"
    sitl = HexaSitl().angle_loop_form({"ATC_RATE_MAX": 90.0}, "roll", 60)
    assert sitl.rate_max == pytest.approx(math.radians(90.0)) and sitl.input_tc == 0.0
    assert HexaSitl().angle_loop_form({}, "yaw", 60) is None  # yaw flies on its rate
    px4 = PX4()
    assert px4.angle_loop_form({"MC_YAWRATE_MAX": 200.0}, "yaw", 250).p_max == 5.0
    assert px4.angle_loop_form({}, "roll", 250).p_max == 12.0
    assert px4.pilot_angle_mode == "STABILIZED"


def test_the_angle_target_shapes_limits_and_lags_as_the_autopilot():
    form = AngleLoopForm(rate_hz=400.0, rate_max=1.0, input_tc=0.15, feedforward=True)
    cmd = np.full(400, math.radians(10.0))
    accel = 5.0
    loop = AngleTarget(4.5, form, cmd, accel_max=accel, lag=1)
    targets = [loop(k, 0.0) for k in range(400)]
    assert targets[0] == 0.0  # a period late
    assert max(abs(x) for x in targets) <= 1.0  # the rate limit
    rates = np.diff(np.concatenate(([0.0], loop.shaped))) * 400.0
    assert np.max(np.abs(np.diff(rates))) <= accel / 400.0 + 1e-12  # the accel limit
    plain = AngleTarget(4.5, AngleLoopForm(rate_hz=60.0), np.full(5, 0.1))
    assert plain(0, 0.0) == pytest.approx(4.5 * 0.1)  # P·Δφ at once, no shaping


def test_arducopter_prediction_includes_the_shaping_and_its_acceleration_limit():
    # A rate plant of ArduCopter's kind (normalised output → rad/s) under its default AC_PID
    plant = ContinuousModel(np.array([300.0]), np.array([0.03, 1.0, 0.0]), 0.004)
    ctl = loop_model("arducopter").controller(
        0.135, 0.135, 0.0036, "roll", rate_hz=400, fltt_hz=20, fltd_hz=20
    )
    from hexagcs.tune.angle import design_angle_loop
    from hexagcs.tune.angle_stage import _measure

    form = ArduCopter().angle_loop_form({}, "roll", 400.0)
    assert (form.input_tc, form.feedforward) == (0.15, True)
    t_rate, _ = closed_rate_loop(plant, ctl, lag=1)
    d = design_angle_loop(t_rate, form, rtol=1e-2)
    assert d.margins.pm_deg >= 30.0 and d.step.overshoot_pct <= 4.0 + 1e-6
    step = math.radians(5.0)
    free = _measure(predicted_angle_step(plant, ctl, d.p, form, step, lag=1), step)
    slow = _measure(predicted_angle_step(plant, ctl, d.p, form, step, 2.0, lag=1), step)
    # the lag's step flown as the linear design says; an acceleration limit ramps it
    assert free["rise_s"] == pytest.approx(d.step.rise_s, rel=0.1)
    assert free["overshoot_pct"] == pytest.approx(d.step.overshoot_pct, abs=1.0)
    assert slow["rise_s"] > 1.1 * free["rise_s"]


def test_verdict_says_what_differs_and_what_to_do():
    pred = {"overshoot_pct": 3.0, "rise_s": 0.3}
    assert verdict(pred, {"overshoot_pct": 3.5, "rise_s": 0.31}) == ("flew as designed", [])
    words, warn = verdict(pred, {"overshoot_pct": 3.0 + OVERSHOOT_AGREE_PCT + 4, "rise_s": 0.3})
    assert words == "rise as designed, overshoot not"
    assert any("lower the angle P" in w for w in warn) and any("identify" in w for w in warn)
    words, _ = verdict(pred, {"overshoot_pct": 3.0, "rise_s": 0.5})
    assert words == "overshoot as designed, rise not"


def test_angle_verification_mission_flies_steps_in_the_angle_mode(sitl_roll):
    _, params, a = sitl_roll
    mission = angle_mission({"roll": a}, HexaSitl())
    (m,) = mission.manoeuvres
    assert mission.path == "pilot" and mission.manual_angle and not mission.position_hold
    assert (m.axis, m.input, m.signal, m.amplitude) == ("roll", "angle", "step", a.step_deg)
    assert mv.manual_mode(m, HexaSitl(), mission.manual_angle) == "STABILIZE"
    assert mv.manual_mode(m, PX4(), True) == "STABILIZED"
    assert mv.manual_mode(m, ArduCopter(), False) == ""  # the hover mode, as before
    rate = parse_mission(
        '[mission]\npath = "pilot"\n[[manoeuvre]]\nname = "r"\naxis = "roll"\n'
        'input = "rate"\nsignal = "step"\namplitude = 20\nduration_s = 1\n',
        __import__("pathlib").Path("r.toml"),
    ).manoeuvres[0]
    assert mv.manual_mode(rate, ArduCopter(), True) == "ACRO"

    # an autopilot without such a mode is refused before flight
    class NoAngleMode(HexaSitl):
        pilot_angle_mode = ""

    problems = vehicle_problems(mission, NoAngleMode(), params)
    assert any("no angle mode" in p for p in problems), problems
    assert not vehicle_problems(mission, HexaSitl(), params)


def test_an_acceleration_limit_ramps_the_step_without_shrinking_it():
    # ArduCopter's ATC_ACCEL_R_MAX slows the shaped command's first change by far more than
    # a 5° step asks for; the prediction flies the ramp, so the step stays 5°.
    plant = ContinuousModel(np.array([300.0]), np.array([0.03, 1.0, 0.0]), 0.004)
    ctl = loop_model("arducopter").controller(
        0.135, 0.135, 0.0036, "roll", rate_hz=400, fltt_hz=20, fltd_hz=20
    )
    tu = AxisTune(axis="roll", plant=plant.to_dict(), params=ctl.params("roll"), controller=ctl)
    params = {"ATC_ACCEL_R_MAX": 110000.0, "ATC_INPUT_TC": 0.15, "ATC_ANG_RLL_P": 4.5}
    a = design_axis(tu, ArduCopter(), params)
    assert a.limits["acceleration"] < 1.0 and a.step_deg == 5.0 and not a.warnings
    assert any("ramps the shaped command" in n for n in a.notes)


def test_arducopter_angles_come_from_its_loop_rate_record_where_logged():
    from hexagcs.autopilots.arducopter.signals import ARDUCOPTER_SIGNALS as s

    assert s.source(("ATT", "Roll"), {"ATT": {}, "ANG": {}}) == ("ANG", "Roll")
    assert s.source(("ATT", "Roll"), {"ATT": {}}) == ("ATT", "Roll")  # older firmware
    assert s.source(("RATE", "R"), {"RATE": {}, "ANG": {}}) == ("RATE", "R")
    assert "ANG" in s.messages() and "ATT" in s.messages()


def test_an_angle_p_no_step_can_verify_is_designed_but_not_uploaded():
    # A log that keeps no attitude (a profile whose signals name none): the angle P is
    # designed and reported, and the vehicle keeps its own.
    import dataclasses

    class NoAttitudeLog(PX4):
        def log_signals(self):
            return dataclasses.replace(super().log_signals(), angle={})

    plant = ContinuousModel(np.array([300.0]), np.array([0.03, 1.0, 0.0]), 0.004)
    ctl = loop_model("px4").controller(0.15, 0.2, 0.003, "roll", rate_hz=250)
    tu = AxisTune(axis="roll", plant=plant.to_dict(), params=ctl.params("roll"), controller=ctl)
    a = design_axis(tu, NoAttitudeLog(), {"MC_ROLL_P": 6.5})
    assert a.design is not None and a.step_deg == 0.0 and a.params == {}
    assert any("not uploaded" in n and "MC_ROLL_P" in n for n in a.notes)
    assert a.as_dict()["uploaded"] is False
    # PX4's own log keeps the attitude and its set-point (quaternions the ULog reader turns
    # into Euler angles): its MC_ROLL_P goes up with the rate gains and is flown.
    a = design_axis(tu, PX4(), {"MC_ROLL_P": 6.5})
    assert a.step_deg > 0 and a.params == {"MC_ROLL_P": round(a.design.p, 3)}
    assert a.predicted["rise_s"] > 0


#: The roll models ``hexagcs autotune missions/thesis_sim.toml`` identified on hexa-sitl
#: (calm, seed 2): an fd(3,1), whose slow unstable pair sits next to a zero at +1.44 rad/s
#: (the truth's pair has its zeros at 0 and −0.05), and the reduction the rate gains were
#: placed on; and those gains.
FD31 = {"num": [1.4882, -2.1401], "den": [1.0, 3.3064, -6.7129, 5.9326], "delay": 0.014205}
REDUCED = {"num": [4032.93], "den": [2782.08, 11432.84, 1.0], "delay": 0.011814}


def _fallback_axis(reduction):
    ctl = loop_model("hexa_sitl").controller(
        23.11, 36.24, 4.158, "roll", rate_hz=60, tf=4.158 * 0.008016, spw=1.0, out_max=100.0
    )
    return AxisTune(axis="roll", plant=FD31, params=ctl.params("roll"), controller=ctl,
                    reduction={"plant": reduction}, model="fd(3,1)",
                    design_model="fd(3,1) reduced")  # fmt: skip


def test_an_angle_p_on_the_reduction_is_conservative_where_the_models_disagree():
    from sitl.headless import merged_params

    params = merged_params({})
    # No angle P carries the fd(3,1)'s slow pair; the reduction agrees with it within
    # 0.3 dB and 14° around the angle crossover (3.5 rad/s): designed for 4 % there.
    a = design_axis(_fallback_axis(REDUCED), HexaSitl(), params)
    assert a.model == "fd(3,1) reduced" and a.trust["trusted"], a.trust
    assert a.trust["band_rad_s"][0] < 2.0 < 7.0 < a.trust["band_rad_s"][1]
    assert 3.5 < a.design.step.overshoot_pct <= 4.0 and a.as_dict()["model_agreement"]
    # A reduction 3 dB off the identified model there: the P leaves more phase margin,
    # and the warning says why and which campaign identifies the plant there.
    louder = {**REDUCED, "num": [REDUCED["num"][0] * 10 ** (3 / 20)]}
    b = design_axis(_fallback_axis(louder), HexaSitl(), params)
    assert not b.trust["trusted"] and b.trust["mag_db"] == pytest.approx(3.0, abs=0.6)
    assert b.design.step.overshoot_pct <= 2.0 + 1e-6
    assert b.design.margins.pm_deg > a.design.margins.pm_deg
    assert any("designed for 2 % overshoot" in w and "chirps start below" in w
               for w in b.warnings), b.warnings  # fmt: skip


def test_an_angle_p_on_another_model_than_the_identified_one_is_checked_against_it():
    # The robust gate's fallback design may be on another identified model than the one
    # identification chose: the two are compared around the angle crossover as well.
    from sitl.headless import merged_params

    params = merged_params({})
    tu = _fallback_axis(None)
    tu.plant, tu.reduction, tu.model = REDUCED, {}, "arx(3,2,2)"
    louder = {**REDUCED, "num": [REDUCED["num"][0] * 10 ** (3 / 20)]}
    (ax,) = angle_stage({"roll": tu}, HexaSitl(), params, {"roll": louder}).values()
    assert not ax.trust["trusted"] and ax.design.step.overshoot_pct <= 2.0 + 1e-6
    assert any("the identified model and arx(3,2,2) differ" in w for w in ax.warnings)


def test_a_campaigns_rate_design_goes_out_with_the_angle_p_designed_on_it():
    # A design from a short campaign in the UI: little D, an integrator as strong as the P.
    # Under the vehicle's angle P 4 its angle loop is unstable on hexa-sitl's exact model
    # (the verification flight rocked ±40° and could not land); the angle P designed on it
    # keeps the margins.
    from hexagcs.tune.angle import angle_margins
    from hexagcs.tune.angle_stage import with_angle_loops

    tu, plant, ctl, params = _sitl_axis(kp=19.66, ki=21.96, kd=0.456, mu=0.0731)
    form = HexaSitl().angle_loop_form(params, "roll", ctl.rate_hz)
    t_rate, _ = closed_rate_loop(plant, ctl, HexaSitl().angle_loop_lag)
    assert angle_margins(params["ATC_ANG_RLL_P"], t_rate, form).pm_deg < 0.0
    untuned = AxisTune("pitch")
    (out, same) = with_angle_loops([tu, untuned], HexaSitl(), params)
    assert same is untuned
    p = out.params["ATC_ANG_RLL_P"]
    assert out.params == {**tu.params, "ATC_ANG_RLL_P": p} and "ATC_ANG_RLL_P" not in tu.params
    margins = angle_margins(p, t_rate, form)
    assert margins.pm_deg >= Thresholds().pm_min_deg and margins.gm_db >= 6.0 - 0.05
    assert any(n.startswith("angle: ATC_ANG_RLL_P") and "was 4" in n for n in out.notes)


def test_a_rate_design_whose_angle_loop_is_refused_says_what_the_rate_gains_would_fly_under():
    from hexagcs.tune.angle_stage import with_angle_loops

    tu = AxisTune(axis="roll", params={"ATC_RAT_RLL_P": 1.0})  # no controller: refused
    (out,) = with_angle_loops([tu], HexaSitl(), {"ATC_ANG_RLL_P": 4.0})
    assert out.params == tu.params
    assert any("ATC_ANG_RLL_P not designed" in w and "ATC_ANG_RLL_P 4" in w for w in out.warnings)
    assert not tu.warnings  # the design handed in is left as it was


# A smoke campaign's roll (chirp from 0.3 Hz): the robust gate's fallback, a slow design on
# twostage(3,3,1), whose slow pole (−0.198) stands where the vehicle has its slow
# unstable pair.
TWOSTAGE = {"num": [9.0045e-05, 1.4905, 4.90572], "den": [1.0, 8.1403, 14.52723, 2.56219],
            "delay": 0.0166665}  # fmt: skip


def _twostage_axis():
    """The smoke campaign's slow fallback roll design on :data:`TWOSTAGE`: (tune, the
    vehicle's default parameters, its controller)."""
    from sitl.headless import merged_params

    ctl = loop_model("hexa_sitl").controller(
        10.12, 5.389, 4.2126, "roll", rate_hz=60, tf=4.2126 * 0.0079127, spw=1.0,
        out_max=100.0, imax=20.0,
    )  # fmt: skip
    tu = AxisTune(axis="roll", plant=TWOSTAGE, params=ctl.params("roll"), controller=ctl,
                  model="twostage(3,3,1)")  # fmt: skip
    return tu, merged_params({}), ctl


def test_an_angle_loop_crossing_below_the_campaigns_excitation_is_marked_extrapolated():
    from sitl.model.linearize import hover_model

    tu, params, ctl = _twostage_axis()
    unaware = design_axis(tu, HexaSitl(), params)
    a = design_axis(tu, HexaSitl(), params, excited_from_hz=0.3)
    # A campaign excited from 0.1 Hz covers the angle loop's band (crossover / 2 up).
    covered = design_axis(tu, HexaSitl(), params, excited_from_hz=0.1)
    assert not covered.trust["extrapolated"] and not covered.warnings
    # At 0.26 Hz, under the 0.3 Hz chirp: the P is kept (a slower angle loop is no safer
    # against the slow unstable pair), the design marked extrapolated, the warning says
    # where a campaign's chirps would have to start.
    assert a.design.crossover < 2 * math.pi * 0.3 and a.trust["extrapolated"]
    assert a.design.p == pytest.approx(unaware.design.p) == pytest.approx(covered.design.p)
    assert a.trust["excited_from_rad_s"] == pytest.approx(0.6 * math.pi)
    assert any("below the campaign's lowest excitation (0.3 Hz)" in w and "chirps start at" in w
               for w in a.warnings), a.warnings  # fmt: skip
    # Why the prediction is no promise there: the vehicle itself (its exact linearisation)
    # flies the same P with no overshoot where the model's slow pole creeps 4 % past.
    assert a.predicted["overshoot_pct"] == pytest.approx(4.0, abs=0.3)
    g = hover_model(params).tf("roll")
    truth = ContinuousModel(
        np.squeeze(g.num[0][0]), np.squeeze(g.den[0][0]), hover_model(params).delay
    )
    rec = predicted_angle_step(truth, ctl, a.design.p, a.form, math.radians(a.step_deg))
    flown = _measure(rec, math.radians(a.step_deg))
    assert a.predicted["overshoot_pct"] - flown["overshoot_pct"] > OVERSHOOT_AGREE_PCT
    # and the verdict puts the difference down to the extrapolation, saying what to fly
    words, warnings = verdict(a.predicted, flown, extrapolated=True)
    assert words == "not as predicted on the extrapolated model"
    assert any("chirps start lower" in w for w in warnings), warnings
    assert verdict(a.predicted, flown)[0] == "rise as designed, overshoot not"


def test_a_mission_names_the_lowest_frequency_it_excites_per_axis():
    from pathlib import Path

    from hexagcs.campaigns.mission import load_mission

    root = Path(__file__).parent.parent / "missions"
    assert load_mission(root / "smoke.toml").lowest_excited() == {"roll": 0.3}
    thesis = load_mission(root / "thesis_sim.toml").lowest_excited()
    assert set(thesis) == {"roll", "pitch", "yaw"} and all(0 < f < 0.3 for f in thesis.values())


def test_a_campaign_tuned_after_its_flight_designs_the_angle_p_below_its_excitation(tmp_path):
    # The campaign screen tunes a flown campaign as autotune uploads its designs: the
    # mission its manifest recorded says where the chirps started, and an angle loop
    # crossing below it is marked extrapolated with the same warning as autotune's.
    from pathlib import Path

    from hexagcs.campaigns.manifest import Manifest, recorded_excitation
    from hexagcs.campaigns.mission import load_mission
    from hexagcs.tune.angle_stage import with_angle_loops

    smoke = Path(__file__).parent.parent / "missions" / "smoke.toml"
    Manifest(tmp_path, load_mission(smoke), resume=False).save()
    excited = recorded_excitation(tmp_path)
    assert excited == {"roll": 0.3} and recorded_excitation(tmp_path / "elsewhere") == {}
    tu, params, _ = _twostage_axis()
    (unaware,) = with_angle_loops([tu], HexaSitl(), params)
    (out,) = with_angle_loops([tu], HexaSitl(), params, excited)
    autotune = design_axis(tu, HexaSitl(), {**params, **tu.params}, excited_from_hz=0.3)
    p = out.params["ATC_ANG_RLL_P"]
    assert p == autotune.params["ATC_ANG_RLL_P"] == unaware.params["ATC_ANG_RLL_P"]
    assert any("below the campaign's lowest excitation (0.3 Hz)" in w for w in out.warnings)
    assert not any("lowest excitation" in w for w in unaware.warnings)
