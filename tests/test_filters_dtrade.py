"""The D term's noise in the joint filter and gain design: predicted from the pre-filter
gyro against the one the logged post-filter gyro gives (ArduCopter SITL's recorded fast
gyro), and the trade that keeps half the current gains' noise with the margin and the
rise (hexagcs.filters.dterm)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hexagcs.autopilots import ArduCopter
from hexagcs.filters import joint, report
from hexagcs.filters.dterm import trade as dtrade
from hexagcs.filters.dterm.noise import dterm_noise, loop_ticks
from hexagcs.filters.dterm.sensitivity import sensitivity_change
from hexagcs.filters.joint.study import filtered_hover, measured_dterm
from hexagcs.ident.modelfile import load_model
from hexagcs.tune.autotune_filters import current_gains
from hexagcs.tune.pipeline import tune_from_models

DATA = Path(__file__).parent / "data"
#: pre- and post-filter GYR of the same samples at 1 kHz (INS_GYRO_FILTER 40, a notch)
SITL_GYR = DATA / "arducopter_sitl_vibration_gyr.bin"
#: the batch sampler's pre- and post-filter batches (of different moments)
SITL_BATCHES = DATA / "arducopter_sitl_batches_loaded.bin"
ROLL_MODEL = DATA / "arducopter_sitl_roll_model.json"
KD = 0.0036  # ArduCopter's default roll and pitch D


def _noise(path):
    _, work = report.analyse(path)
    return joint.NoiseStudy.from_analysis(work), work["g"]


def _own(noise, g, axis):
    own = ArduCopter().filter_model().from_params(g.params, noise.current.gyro_rate_hz, axis)
    return replace(own, gyro_lpf_order=noise.current.gyro_lpf_order)


@pytest.mark.parametrize(("path", "tolerance"), [(SITL_GYR, 0.02), (SITL_BATCHES, 0.25)])
def test_the_predicted_dterm_noise_is_the_one_the_logged_gyro_gives(path, tolerance):
    """The D term of the pre-filter gyro run through the vehicle's own filters (what the
    design predicts for any filters) against the D term of the gyro the vehicle filtered
    and logged: within 2 % on the same samples (raw IMU logging's GYR), within 25 % from
    the batch sampler, whose pre- and post-filter batches are of different moments."""
    noise, g = _noise(path)
    assert noise.measured_pre and len(noise.post_quiet) >= 3
    fs = float(np.median([b.fs for b in noise.hover_batches]))
    # the gyro filters are every axis's: the pre-filter gyro through them once
    filtered = filtered_hover(noise, _own(noise, g, "roll"))
    for axis in ("roll", "pitch"):
        own = _own(noise, g, axis)
        predicted = dterm_noise(filtered, fs, own, KD, axis)
        measured = measured_dterm(noise, own, KD, axis)
        assert measured > 1e-5, measured
        assert predicted == pytest.approx(measured, rel=tolerance), (axis, predicted, measured)
        # the prediction follows the filters: a 10 Hz D-term low-pass takes much of it
        low = replace(own, dterm_lpf_hz=10.0)
        assert dterm_noise(filtered, fs, low, KD, axis) < 0.8 * predicted


def _fly(table):
    return lambda o: replace(o, rise_s=table[o.kd][0], overshoot_pct=table[o.kd][1])


def _option(kd, noise, pm=50.0, fd=20.0):
    return dtrade.Option(fd, complex(-20, 20), 3.0, 0.1, 1.0, kd, pm, noise)


def test_the_trade_keeps_half_the_noise_the_margin_and_the_rise():
    """Of the designs with the margin, a flown step as designed and half the current gains'
    D-term noise, the quietest whose rise keeps the current gains' (within 1.1x); a quieter
    design that rises too slowly or lacks the margin is not it."""
    ref = dtrade.Reference(kd=KD, measured=1.0, predicted=0.8, rise_s=0.020)
    options = [
        _option(1e-3, 0.8),  # fast and noisy
        _option(2e-3, 0.45),  # within the rise
        _option(3e-3, 0.40),  # quieter and within the rise: this one
        _option(4e-3, 0.2),  # quieter still, too slow
        _option(5e-3, 0.1, pm=40.0),  # quietest, without the margin
    ]
    steps = {1e-3: (0.018, 5.0), 2e-3: (0.021, 5.0), 3e-3: (0.0215, 8.0), 4e-3: (0.030, 3.0),
             5e-3: (0.019, 30.0)}  # fmt: skip
    pick, why = dtrade.choose(options, ref, _fly(steps))
    assert pick.kd == 3e-3 and pick.rise_s == 0.0215, why
    assert "0.40x the current gains'" in why and "within 1.1x of the current gains'" in why
    # measured noise is the reference: with only the prediction the target moves
    assert dtrade.Reference(KD, None, 0.8, 0.020).noise_target == pytest.approx(0.4)
    # an overshoot over the axis's bound is not kept
    pick, _ = dtrade.choose(options, ref, _fly(steps), overshoot_max=6.0)
    assert pick.kd == 2e-3
    # when no quiet design keeps the current gains' rise, the quietest near the fastest
    # quiet one: half the noise comes first
    slow = {**steps, 2e-3: (0.026, 5.0), 3e-3: (0.027, 5.0), 4e-3: (0.028, 3.0)}
    pick, why = dtrade.choose(options, ref, _fly(slow))
    assert pick.kd == 4e-3 and "fastest such design" in why, why
    # nothing quiet enough: no trade, and why
    pick, why = dtrade.choose(options[:1], ref, _fly(steps))
    assert pick is None and "0.5x" in why


@pytest.mark.timeout(600)
def test_the_joint_design_chooses_a_design_with_half_the_noise():
    """ArduCopter SITL's vibrating gyro (pre-filter GYR) and its identified roll model with
    ArduCopter's default gains: a design with half their D-term noise, the margin and the
    rise exists, and the joint design chooses one; its noise is predicted with the gains
    and filters it chose, and the measured noise of the current gains is reported."""
    noise, g = _noise(SITL_GYR)
    params = dict(g.params)
    p = ArduCopter()
    loop = p.tuning_loop(params)
    model = load_model(ROLL_MODEL)
    how = {"autopilot": "arducopter", "settings": p.controller_settings(params, "roll"),
           "overshoot_max": p.design_overshoot_max.get("roll", math.inf)}  # fmt: skip
    tu, _ = tune_from_models("roll", [model], model, loop, **how)
    kd, ctl = current_gains(p, params, "roll", loop)
    assert kd == pytest.approx(KD)
    axes = {"roll": joint.AxisInput(model, tu, how, kd, ctl)}
    jd = joint.design(noise, axes, loop, params)
    a = jd.axes["roll"]
    dn = a["dterm_noise"]
    assert dn["traded"], dn
    assert dn["current_measured"] == pytest.approx(dn["current"], rel=0.02)
    assert dn["target"] == pytest.approx(0.5 * dn["current_measured"])
    assert dn["chosen"] <= dn["target"], dn
    assert a["margins"]["pm_deg"] >= dtrade.PM_FLOOR_DEG - 1.0, a["margins"]
    assert a["rise"]["flown_s"] <= 1.02 * a["rise"]["limit_s"], a["rise"]
    # the design flies the traded pair and D-term low-pass, with the KD the noise is of
    pick = next(t for t in jd.candidates if t["chosen"])["trade"]["roll"]["pick"]
    assert a["tune"].kd == pytest.approx(pick["kd"], rel=0.02)
    assert a["dterm_lpf_hz"] == pick["dterm_lpf_hz"]
    assert dn["chosen"] == pytest.approx(pick["noise"], rel=0.05)
    line = next(x for x in jd.lines if x.startswith("roll: "))
    assert "measured" in line and "predicted" in line


def test_the_report_gives_the_flown_dterm_noise_against_the_predicted():
    from hexagcs.tune.autotune_report import verified_noise_lines

    filt = {"design": {"axes": {"roll": {"dterm_noise": {"chosen": 3e-5, "current": 3e-4,
                                                           "current_measured": 4e-4}}}},
            "verified": {"dterm_noise": {"roll": {"from_post_filter_gyro": 4e-5, "logged": None},
                                         "yaw": {"from_post_filter_gyro": None}}}}  # fmt: skip
    assert verified_noise_lines(filt) == [
        "roll: D-term noise flown 4e-05 in hover (predicted 3e-05; the previous gains' "
        "0.0004: 0.10x)"
    ]


# -- the loop's own motion in the D term ---------------------------------------------------

#: the quiet hover gyro of two ArduCopter SITL flights with motor vibration: the
#: identification campaign under the default gains (pre- and post-filter batches) and the
#: verification under ArduPilot's AutoTune's (post-filter), with their parameters
HOVER = DATA / "arducopter_sitl_dterm_hover"
#: the campaign's identified models (controller output to the filtered gyro)
VIB_MODELS = {ax: DATA / f"arducopter_sitl_vib_{ax}_model.json" for ax in ("roll", "pitch")}


def _hover():
    import json

    return np.load(HOVER.with_suffix(".npz")), json.loads(HOVER.with_suffix(".json").read_text())


def _fset(meta, axis):
    own = ArduCopter().filter_model().from_params(meta["params"], meta["gyro_rate_hz"], axis)
    return replace(own, gyro_lpf_order=meta["gyro_lpf_order"])


def test_the_dterm_noise_of_other_gains_follows_the_loops_sensitivity():
    """The D term in hover is mostly the loop's own motion near its resonance, which moves
    with the gains: predicted from the default gains' campaign for AutoTune's gains (KD six
    times smaller, the same filters), the gyro reshaped by the loop's change of sensitivity
    (|S_new/S_old| on the identified model) gives AutoTune's D term against the defaults'
    as flown closer than the gyro as the defaults flew it."""
    from hexagcs.continuous import as_continuous
    from hexagcs.filters import analysis
    from hexagcs.filters.logdata import GyroBatch

    arrays, meta = _hover()
    d, a = meta["defaults"], meta["autotune"]
    fs = d["fs_hz"]
    lm = ArduCopter().loop_model()
    errors = {}
    for axis, code in (("roll", "RLL"), ("pitch", "PIT")):
        fd, fa = _fset(d, axis), _fset(a, axis)
        kd_d, kd_a = d["params"][f"ATC_RAT_{code}_D"], a["params"][f"ATC_RAT_{code}_D"]
        assert kd_a < 0.2 * kd_d
        pre = [GyroBatch(0.0, fs, x, False) for x in arrays["defaults_pre"]]
        thr = arrays["defaults_pre_throttle"]
        through = [analysis.filter_batch(fa, b, t).xyz for b, t in zip(pre, thr, strict=True)]
        measured_d = dterm_noise(list(arrays["defaults_post"]), fs, fd.with_rates(fs), kd_d, axis)
        measured_a = dterm_noise(list(arrays["autotune_post"]), fs, fa.with_rates(fs), kd_a, axis)
        predicted_d = dterm_noise(through, fs, fd, kd_d, axis)
        plant = as_continuous(load_model(VIB_MODELS[axis]).continuous)
        ctl_d, ctl_a = (
            lm.flown_controller(d["params"], axis),
            lm.flown_controller(a["params"], axis),
        )
        flat = dterm_noise(through, fs, fa, kd_a, axis)
        shaped = dterm_noise(through, fs, fa, kd_a, axis,
                                   sensitivity_change(plant, ctl_a, ctl_d))  # fmt: skip
        # the same controller changes nothing
        same = dterm_noise(through, fs, fa, kd_a, axis,
                                 sensitivity_change(plant, ctl_d, ctl_d))  # fmt: skip
        assert same == pytest.approx(flat, rel=0.01)
        flown = measured_a / measured_d
        errors[axis] = (abs(shaped / predicted_d / flown - 1), abs(flat / predicted_d / flown - 1))
        assert errors[axis][0] < errors[axis][1], (axis, errors)
    # AutoTune's D term against the defaults' as flown within 25 % on both axes (reshaped:
    # 19 and 14 %; the gyro as the defaults flew it: 51 and 37 %)
    assert max(e[0] for e in errors.values()) < 0.25, errors
    assert min(e[1] for e in errors.values()) > 0.3, errors


def test_the_low_pass_kept_is_the_quietest_that_keeps_the_rise():
    """Of the gyro low-passes traded, the one whose axes have the most designs keeping the
    rise, then the quietest against the current gains' noise: a lower low-pass whose
    designs are quieter wins where they keep the rise, not where they only came within
    1.1x of the fastest quiet design."""
    ref = dtrade.Reference(kd=KD, measured=1.0, predicted=1.0, rise_s=0.020)
    refs = {"roll": ref, "pitch": ref}

    def pick(noise, rise):
        return replace(_option(1e-3, noise), rise_s=rise)

    per_lpf = {
        20.0: {"roll": pick(0.3, 0.019), "pitch": pick(0.3, 0.019)},
        15.0: {"roll": pick(0.2, 0.020), "pitch": pick(0.2, 0.021)},
        10.0: {"roll": pick(0.05, 0.030), "pitch": pick(0.05, 0.030)},
    }
    assert dtrade.rank_lpf(per_lpf, refs) == 15.0
    # equals in rise and noise: the highest cutoff, the least lag on P and I
    per_lpf[15.0] = per_lpf[20.0]
    assert dtrade.rank_lpf(per_lpf, refs) == 20.0
    # none keeps the rise: the quietest of the most traded
    slow = {f: {ax: replace(o, rise_s=0.03) for ax, o in p.items()} for f, p in per_lpf.items()}
    assert dtrade.rank_lpf(slow, refs) == 10.0


def test_the_trade_flies_the_quietest_first_and_stops_at_the_rise():
    """The quietest design that keeps the rise is found flying the quiet designs quietest
    first: the ones quieter than it (too slow) and it are flown, no more."""
    ref = dtrade.Reference(kd=KD, measured=1.0, predicted=1.0, rise_s=0.020)
    options = [_option(k * 1e-3, n) for k, n in ((1, 0.45), (2, 0.40), (3, 0.30), (4, 0.20))]
    steps = {1e-3: (0.018, 5.0), 2e-3: (0.0215, 5.0), 3e-3: (0.021, 5.0), 4e-3: (0.030, 5.0)}
    flown = []

    def fly(o):
        flown.append(o.kd)
        return _fly(steps)(o)

    pick, _ = dtrade.choose(options, ref, fly)
    assert pick.kd == 3e-3 and flown == [4e-3, 3e-3]


def test_a_design_at_a_pole_pair_takes_the_kp_step_along_its_locus():
    """The trade's design is flown again at its pole pair and at its KP along the root
    locus (``kp_step`` times the −mα rule's smallest KP)."""
    import json

    meta = json.loads(HOVER.with_suffix(".json").read_text())["defaults"]
    p = ArduCopter()
    loop = p.tuning_loop(meta["params"])
    model = load_model(VIB_MODELS["roll"])
    lam = complex(-25.2, 12.2049)
    settings = p.controller_settings(meta["params"], "roll")
    how = {"autopilot": "arducopter", "lam": lam, "m": 3.0}
    base, _ = tune_from_models("roll", [model], model, loop, settings=settings, **how)
    step, _ = tune_from_models("roll", [model], model, loop,
                               settings={**settings, "kp_step": 1.35}, **how)  # fmt: skip
    assert base.params and step.params
    assert step.kp == pytest.approx(1.35 * base.kp, rel=1e-6)
    assert step.lam == pytest.approx(base.lam) and step.kd != pytest.approx(base.kd)


def test_the_dterm_noise_reads_the_gyro_at_the_loops_ticks():
    """A 1 kHz gyro under ArduCopter's 400 Hz loop is 2.5 samples a tick: the D term of
    the same batches is the same whether the log's rate came out a hair under or over
    1 kHz (every second or every third sample before), and the loop reads the latest
    sample at each tick."""
    arrays, meta = _hover()
    a = meta["autotune"]
    fset = _fset(a, "roll")
    post = list(arrays["autotune_post"])
    kd = a["params"]["ATC_RAT_RLL_D"]
    under = dterm_noise(post, 999.99, fset.with_rates(999.99), kd, "roll")
    over = dterm_noise(post, 1000.01, fset.with_rates(1000.01), kd, "roll")
    assert under == pytest.approx(over, rel=0.01)
    ticks = loop_ticks(11, 1000.0, 400.0)
    assert list(ticks) == [0, 2, 5, 7, 10]
    assert list(loop_ticks(4, 400.0, 400.0)) == [0, 1, 2, 3]
