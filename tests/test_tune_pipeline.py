"""One path from models to gains: the UI's pole choice goes through the gate and fallbacks
autotune uses, and the CLI's design is the pipeline's."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from hexagcs.continuous import ContinuousModel
from hexagcs.ident import identify
from hexagcs.ident.synthetic import ROLL_RATE_TF, exp_chirp, plant_data
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.dominant_poles import design
from hexagcs.tune.pipeline import (
    FIT_NEAR_PCT,
    MIN_FIT_PCT,
    AxisTune,
    TuneSource,
    all_gains,
    design_at,
    fastest_flown,
    near_fit_pct,
    retune,
    tune_from_models,
    validation_trace,
)

THESIS_POLE = complex(-2, 4)


@pytest.fixture(scope="module")
def roll_data():
    num, den = ROLL_RATE_TF
    kw = dict(num=num, den=den, noise_std=0.002, axis="roll")
    est = plant_data(exp_chirp(0.1, 5.0, 40.0, 60.0, seed=0), 1 / 60, seed=1, **kw)
    val = plant_data(exp_chirp(0.1, 5.0, 20.0, 60.0, seed=2), 1 / 60, seed=3, **kw)
    return est, val


@pytest.fixture(scope="module")
def roll(roll_data):
    est, val = roll_data
    r = identify(est, "arx", validation=val, detrend=None)
    return r.models[0], r.val


def test_a_given_pole_is_placed_on_the_best_model(roll):
    model, _ = roll
    tu, used = tune_from_models("roll", [model], model, OnboardLoop(), lam=THESIS_POLE, m=3.0)
    assert used is model and tu.lam == THESIS_POLE and tu.m == 3.0
    d = design(model.continuous, THESIS_POLE, 3.0)
    assert (tu.kp, tu.ki, tu.kd) == pytest.approx((d.kp, d.ki, d.kd), rel=1e-12)
    # The command line's design is the same step of the same pipeline.
    cli = design_at("roll", model.continuous, THESIS_POLE, 3.0, OnboardLoop())
    assert cli.params == tu.params and cli.warnings == tu.warnings


def test_tuning_again_by_hand_keeps_the_minimum_fit_gate(roll):
    model, val = roll
    poor = dataclasses.replace(model, fit_sim=MIN_FIT_PCT - 5.0)
    first = AxisTune("roll", source=TuneSource([poor], poor, val))
    (again,) = retune([first], OnboardLoop(), lam=THESIS_POLE, m=3.0)
    assert again.params == {} and all_gains([again]) == {}
    assert again.warnings[0].startswith("not tuned: no model fits its validation data to 50 %")
    assert again.source is first.source  # kept, to tune again later


def _slow_zero(model):
    """A better-fitting model with a zero at −0.1: a closed-loop pole stays by it, so no KP
    puts the other poles left of −mα (§6.3, the thesis's yaw)."""
    cont = ContinuousModel(np.array([8.6, 0.86]), np.array([1.0, 4.3, 0.6]))
    return dataclasses.replace(
        model, structure="oe", orders={"nb": 2, "nf": 2, "nk": 1}, continuous=cont,
        fit_sim=model.fit_sim + 0.01,
    )  # fmt: skip


def test_a_given_pole_the_best_model_cannot_take_goes_to_the_next_model(roll):
    model, _ = roll
    slow = _slow_zero(model)
    alone, _ = tune_from_models("roll", [slow], slow, OnboardLoop(), lam=THESIS_POLE, m=3.0)
    assert alone.params == {} and alone.lam is None
    assert alone.warnings[0] == "no identified model gave a feasible design"
    assert "m = 1.5: no KP" in alone.warnings[1]  # m was relaxed to the last before giving up
    tu, used = tune_from_models("roll", [slow, model], slow, OnboardLoop(), lam=THESIS_POLE, m=3.0)
    assert used is model and tu.params and tu.lam == THESIS_POLE
    assert tu.warnings[0].startswith(f"designed on {model.name} with m = 3: the best model")


def test_the_validation_plot_shows_the_model_the_gains_were_designed_on(roll):
    model, val = roll
    tu, _ = tune_from_models("roll", [model], model, OnboardLoop(), lam=THESIS_POLE, m=3.0)
    tu.source = TuneSource([model], model, val)
    t, y, ysim = validation_trace(tu)
    assert t[0] == 0.0 and len(t) == len(y) == len(ysim) == len(val.y)
    assert tu.model == model.name and tu.fit == model.fit_sim
    assert np.corrcoef(y, ysim)[0, 1] > 0.95


# ArduCopter SITL hexa models from its SYSTEMID chirps (RATE.ROut → RATE.R, rad/s per unit
# of normalised output; the 400 Hz loop's delay): roll and yaw process(P2), and an
# oe(3,3,1) of another campaign's roll with a resonance at 246 rad/s and a right-half-plane
# zero pair whose only pole pairs with the margin are slow.
AC_ROLL = ContinuousModel(np.array([18946.24]), np.array([1.0, 65.45678, 218.56662]), 0.0037505)
AC_YAW = ContinuousModel(np.array([1865.5484]), np.array([1.0, 133.58633, 263.09369]), 0.0037505)
AC_ROLL_OE = ContinuousModel(
    np.array([3.1876760881e03, -2.2174629918e05, 2.0713638202e07]),
    np.array([1.0, 1.1279570410e01, 6.0702699404e04, 3.3158802569e05]),
    0.0037505,
)
AC_LOOP = OnboardLoop(rate_hz=400.0, out_max=1.0, step=np.radians(20.0))


def test_an_overshoot_target_trades_rise_for_overshoot():
    from hexagcs.autopilots import ArduCopter
    from hexagcs.tune.pipeline import tune_axis

    free = tune_axis("yaw", AC_YAW, AC_LOOP, autopilot="arducopter")
    bound = ArduCopter.design_overshoot_max["yaw"]
    assert set(ArduCopter.design_overshoot_max) == {"yaw"}
    held = tune_axis("yaw", AC_YAW, AC_LOOP, autopilot="arducopter", overshoot_max=bound)
    assert free.flown["overshoot_pct"] > 15.0
    assert held.flown["overshoot_pct"] <= bound < free.flown["overshoot_pct"]
    assert free.flown["rise_s"] < held.flown["rise_s"] < 0.1
    assert not any("design target" in w for w in held.warnings)
    # a target no pair keeps: the fastest pair that passes the rest, and the warning
    none = tune_axis("yaw", AC_YAW, AC_LOOP, autopilot="arducopter", overshoot_max=1.0)
    assert none.params and none.flown["overshoot_pct"] > 1.0
    assert any(w.startswith("flown overshoot") and "yaw design target" in w for w in none.warnings)


def test_a_slightly_better_fit_with_only_slow_pairs_gives_way_to_a_faster_design(roll):
    model, _ = roll
    slow = dataclasses.replace(model, continuous=AC_ROLL_OE, fit_sim=80.0)
    fast = dataclasses.replace(
        model, structure="oe", orders={"nb": 1, "nf": 2, "nk": 1}, continuous=AC_ROLL,
        fit_sim=78.0,
    )  # fmt: skip
    how = dict(autopilot="arducopter")
    alone, _ = tune_from_models("roll", [slow], slow, AC_LOOP, **how)
    assert alone.params and alone.flown["rise_s"] > 0.2  # the slow pair was all it had
    tu, used = tune_from_models("roll", [slow, fast], slow, AC_LOOP, **how)
    assert used is fast and tu.flown["rise_s"] < 0.04
    assert tu.warnings[0].startswith(f"designed on {fast.name} (78.0 % fit): its flown step")
    # beyond the near window (FIT_NEAR_PCT, or a quarter of the misfit: 5 points at 80 %)
    # the better fit decides, however slow its design
    assert near_fit_pct(80.0) == 5.0 and near_fit_pct(95.0) == FIT_NEAR_PCT
    far = dataclasses.replace(fast, fit_sim=80.0 - near_fit_pct(80.0) - 0.5)
    tu, used = tune_from_models("roll", [slow, far], slow, AC_LOOP, **how)
    assert used is slow


def test_the_fastest_flown_of_near_fits_is_chosen_the_first_on_a_tie():
    from types import SimpleNamespace

    a = SimpleNamespace(name="arx(4,3,1)", fit_sim=70.0)
    b = SimpleNamespace(name="process(P2)", fit_sim=68.5)
    slow = AxisTune("pitch", flown={"rise_s": 0.3}, warnings=["x"])
    quick = AxisTune("pitch", flown={"rise_s": 0.03})
    same = AxisTune("pitch", flown={"rise_s": 0.3})
    assert fastest_flown([(slow, a), (same, b)])[0] is slow
    tu, model = fastest_flown([(slow, a), (quick, b)])
    assert tu is quick and model is b
    assert tu.warnings == [
        "designed on process(P2) (68.5 % fit): its flown step rises in 30 ms, that of "
        "arx(4,3,1) (70.0 %, within 7.5 points) in 300 ms"
    ]


def test_a_profile_s_process_types_compete_beside_identification_s_pick(roll_data):
    from hexagcs.tune.pipeline import ident_and_tune

    est, val = roll_data
    tu, _, _ = ident_and_tune("roll", est, val, None, OnboardLoop())
    own = [x for x in tu.source.models if x.structure == "process"]
    assert len(own) == 1  # identification keeps the one process type it chose
    other = next(t for t in ("P1", "P2", "P3") if t != own[0].orders["type"])
    tu, _, _ = ident_and_tune(
        "roll", est, val, None, OnboardLoop(), process_types=(own[0].orders["type"], other)
    )
    types = [x.orders["type"] for x in tu.source.models if x.structure == "process"]
    assert sorted(types) == sorted({own[0].orders["type"], other})  # added once, not twice
    assert tu.params


def test_a_design_must_hold_on_the_models_the_data_cannot_tell_apart():
    from types import SimpleNamespace

    from hexagcs.tune.pipeline import PM_HOLD, _flown_on, tune_axis
    from hexagcs.tune.plant import Plant

    # two fits alike but for the delay: the one with less of it takes a faster pair that
    # the other would fly with too little margin
    settings = {"fltd_hz": 20.0, "fltt_hz": 20.0, "flte_hz": 0.0}
    late = Plant([46822.0], [1.0, 132.1, 269.2], 0.008)
    early = Plant([46822.0], [1.0, 132.1, 269.2], 0.002)
    a = SimpleNamespace(name="process(P2D)", fit_sim=90.0, continuous=late)
    b = SimpleNamespace(name="arx(2,1,1)", fit_sim=89.0, continuous=early)

    def designs():
        return [
            (tune_axis("roll", m.continuous, AC_LOOP, autopilot="arducopter", settings=settings), m)
            for m in (a, b)
        ]

    (on_a, _), (on_b, _) = designs()
    assert on_b.flown["rise_s"] < on_a.flown["rise_s"]
    pm_b_on_a, _, _ = _flown_on(on_b, late, AC_LOOP)
    pm_a_on_b, os_a_on_b, _ = _flown_on(on_a, early, AC_LOOP)
    assert pm_b_on_a < PM_HOLD <= pm_a_on_b
    assert os_a_on_b <= on_a.flown["overshoot_pct"] + 10.0
    # on their own models alone the faster one would fly; flown on both, the one that holds
    assert fastest_flown(designs())[1] is b
    tu, model = fastest_flown(designs(), AC_LOOP)
    assert model is a and tu.model != "arx(2,1,1)"
    assert not any("does not hold" in w for w in tu.warnings)


def test_ardupilot_autotune_ends_on_each_of_its_failures_as_on_success():
    from hexagcs.tune.ardupilot_autotune import autotune_ended

    going = ["AutoTune: Roll Rate D Down 0%", "AutoTune: p=0.13 d=0.0005"]
    assert not autotune_ended(going)
    for last in (
        "AutoTune: Success",
        "AutoTune: Failed",
        "AutoTune: Failed to level, please tune manually",
        "AutoTune: Rate D Gain Determination Failed",
        "AutoTune: Rate P Gain Determination Failed",
        "AutoTune: Angle P Gain Determination Failed",
        "AutoTune: Twitch Size Determination Failed",
    ):
        assert autotune_ended([*going, last]), last


def test_three_autotunes_in_a_row_keep_the_derivative_filter():
    from hexagcs.tune.pipeline import tune_axis
    from hexagcs.tune.plant import Plant

    # the SITL hexarotor's roll as identified; each design starts from the vehicle as the
    # one before left it (its FLTD), as repeated autotunes of one vehicle do
    plant = Plant([46822.0], [1.0, 132.1, 269.2], 0.004)
    settings = {"fltd_hz": 20.0, "fltt_hz": 20.0, "flte_hz": 0.0}
    seen = []
    for _ in range(3):
        tu = tune_axis("roll", plant, AC_LOOP, autopilot="arducopter", settings=settings)
        seen.append((tu.params["ATC_RAT_RLL_FLTD"], tu.kp, tu.lam))
        settings = {**settings, "fltd_hz": tu.params["ATC_RAT_RLL_FLTD"]}
    assert seen[0] == seen[1] == seen[2]
    assert seen[0][0] in (20.0, 40.0)


def test_tuning_again_needs_the_loop_the_axis_was_tuned_for(roll):
    from hexagcs.errors import UsageError

    model, val = roll
    untuned = AxisTune("roll", source=TuneSource([model], model, val))  # no loop recorded
    with pytest.raises(UsageError, match="tuned for no rate loop"):
        retune([untuned], lam=THESIS_POLE, m=3.0)
    (again,) = retune([untuned], OnboardLoop(), lam=THESIS_POLE, m=3.0)
    assert again.params


def test_a_design_target_no_pair_keeps_takes_the_fastest_pair_and_says_so():
    # On the smoke campaign's roll model (a slow unstable pole, as hexa-sitl's rate plants
    # have) every pair of the grid with the margin flies 21 % or more: the PID's zeros and
    # the unstable pole, not the dominant pair, make the overshoot (why hexa-sitl's profile
    # has no target). A target of 8 % then takes the fastest pair that passes the rest and
    # says so, in the design and in a fallback of the robust gate alike.
    from hexagcs.autopilots.hexa_sitl.profile import HexaSitl
    from hexagcs.tune.pipeline import checked_fallback, fallback_designs, tune_axis

    assert not HexaSitl.design_overshoot_max
    bound = {"roll": 8.0}
    roll = {
        "num": [0.00489092028237792, 1.5382857463709434],
        "den": [1.0, 4.5003151609091105, -1.0022157803470815],
        "delay": 0.01666649999666651,
    }
    loop = OnboardLoop()
    free = tune_axis("roll", roll, loop)
    held = tune_axis("roll", roll, loop, overshoot_max=bound["roll"])
    assert held.lam == free.lam and held.flown["overshoot_pct"] > 20.0
    assert not any("design target" in w for w in free.warnings)
    assert held.warnings[-1].startswith("flown overshoot 21 % > 8 % (the roll design target)")
    model = SimpleNamespace(name="arx(2,2,1)", fit_sim=90.0, continuous=roll)
    (group,) = list(fallback_designs("roll", [model], loop))
    fast = next(tu for tu in group if tu.lam == free.lam)
    ok, _ = checked_fallback(fast, loop)
    assert ok is not None and not any("design target" in w for w in ok.warnings)
    over, _ = checked_fallback(fast, loop, bound["roll"])
    assert over is not None and "roll design target" in over.warnings[-1]
