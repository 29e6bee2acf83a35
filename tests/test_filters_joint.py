"""The joint filter and gain design (hexagcs.filters.joint): the filters' lag in the loop
the gains are designed on, the trade of each peak's attenuation against phase margin, and
every filter change with its reason; on synthetic gyro data and on real logs."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hexagcs.autopilots import ArduCopter
from hexagcs.autopilots.arducopter.filters import ArduPilotFilters
from hexagcs.continuous import ContinuousModel
from hexagcs.filters import joint, report
from hexagcs.filters.joint.filter_change import delay_change, gyro_change, margins_with, on_axis
from hexagcs.filters.joint.redesign import redesign
from hexagcs.filters.joint.screening import PM_BUDGET_DEG
from hexagcs.filters.logdata import GyroBatch, GyroLog
from hexagcs.ident.model import Model
from hexagcs.ident.modelfile import load_model
from hexagcs.tune.autotune_filters import current_gains
from hexagcs.tune.pipeline import PM_WANTED, tune_from_models

DATA = Path(__file__).parent / "data"
REAL = DATA / "arducopter_4.3.7_quad_gyro_batches.bin"
SITL_GYR = DATA / "arducopter_sitl_vibration_gyr.bin"
YAW_MODEL = DATA / "arducopter_sitl_yaw_model.json"
FS = 1000.0


def synthetic_log(seed: int = 3) -> GyroLog:
    """Pre-filter gyro at 1 kHz of a hover at throttle 0.3–0.45: motor harmonics at
    f0 = 150·sqrt(throttle/0.35) Hz (the fundamental and the second, 4 and 2 deg/s), white
    noise, a slow rocking at 1 Hz; ArduCopter's defaults (20 Hz low-pass, no notch)."""
    rng = np.random.default_rng(seed)
    batches = []
    t_thr, thr = [], []
    for k in range(24):
        t0 = k * 1.1
        throttle = 0.3 + 0.15 * (k % 6) / 5
        t = t0 + np.arange(1024) / FS
        f0 = 150.0 * math.sqrt(throttle / 0.35)
        xyz = np.empty((1024, 3))
        for ax in range(3):
            ph = rng.uniform(0, 2 * np.pi, 2)
            xyz[:, ax] = (np.radians(4.0) * np.sin(2 * np.pi * f0 * t + ph[0])
                          + np.radians(2.0) * np.sin(4 * np.pi * f0 * t + ph[1])
                          + np.radians(0.05) * rng.standard_normal(1024)
                          + np.radians(1.0) * np.sin(2 * np.pi * t))  # fmt: skip
        batches.append(GyroBatch(t0, FS, xyz, False))
        t_thr += [t0, t0 + 1.0239]
        thr += [throttle, throttle]
    params = {"INS_GYRO_FILTER": 20.0, "SCHED_LOOP_RATE": 400.0, "ATC_RAT_RLL_FLTD": 20.0,
              "ATC_RAT_RLL_FLTE": 0.0, "MOT_THST_HOVER": 0.37}  # fmt: skip
    return GyroLog(Path("synthetic.bin"), "ArduPilot", "GYR", batches, params,
                   (np.array(t_thr), np.array(thr)), model=ArduPilotFilters())  # fmt: skip


def p2_model() -> Model:
    """A rate plant like ArduCopter SITL's (normalised output to rad/s), fitting its data."""
    cont = ContinuousModel(np.array([2000.0]), np.array([1.0, 140.0, 270.0]), 0.004)
    return Model("process", {"type": "P2"}, 0.01, np.ones(1), np.zeros(2), continuous=cont,
                 fit_sim=95.0)  # fmt: skip


def how_for(params, axis="roll"):
    p = ArduCopter()
    return {"autopilot": "arducopter", "settings": p.controller_settings(params, axis),
            "overshoot_max": p.design_overshoot_max.get(axis, math.inf)}  # fmt: skip


#: The design tests wait for a core on a loaded machine: each gain design (the pole grid,
#: its flown steps) takes 10-20 s alone, and several times that beside running SITLs.
pytestmark = pytest.mark.timeout(900)
_BASELINE: dict = {}


def sitl_model_tune(params):
    """The yaw model identified on ArduCopter's SITL, and its roll design on ArduCopter's
    loop for ``params`` (designed once per loop for the tests that share it)."""
    model = load_model(YAW_MODEL)
    loop = ArduCopter().tuning_loop(params)
    how = how_for(params)
    key = (loop.rate_hz, loop.out_max, tuple(sorted(how["settings"].items())))
    if key not in _BASELINE:
        _BASELINE[key] = tune_from_models("roll", [model], model, loop, **how)[0]
    return model, _BASELINE[key], loop, how


def screened_on_sitl_model(noise, work) -> joint.JointDesign:
    """The screened joint design (no second gain design) of a log's gyro for roll, with
    the yaw model identified on ArduCopter's SITL as the plant."""
    params = dict(work["g"].params)
    model, tu, loop, how = sitl_model_tune(params)
    axes = {"roll": joint.AxisInput(model, tu, how)}
    return joint.design(noise, axes, loop, params, redesign_gains=False)


@pytest.fixture(scope="module")
def synthetic():
    g = synthetic_log()
    _, work = report.analyse_gyro(g)
    noise = joint.NoiseStudy.from_analysis(work)
    model = p2_model()
    params = dict(g.params)
    loop = ArduCopter().tuning_loop(params)
    how = how_for(params)
    tu, _ = tune_from_models("roll", [model], model, loop, **how)
    # the vehicle's current gains (ArduCopter's defaults): the D-term noise's reference
    kd, ctl = current_gains(ArduCopter(), params, "roll", loop)
    jd = joint.design(noise, {"roll": joint.AxisInput(model, tu, how, kd, ctl)}, loop, params)
    return noise, model, tu, jd, params, loop, how


def test_delay_change_is_the_filters_lag_at_the_crossover():
    """A second-order Butterworth at fc lags by atan(√2 x/(1 − x²)), x = f/fc, at f."""
    cur = ArduPilotFilters().from_params({"INS_GYRO_FILTER": 20.0}, 1000.0, "roll")
    faster = replace(cur, gyro_lpf_hz=80.0)
    w = 2 * math.pi * 8.0

    def lag(fc):  # the analog prototype; the bilinear transform pre-warps its cutoff only
        x = 8.0 / fc
        return math.atan2(math.sqrt(2) * x, 1 - x * x)

    expected = (lag(80.0) - lag(20.0)) / w
    assert delay_change(cur, faster, w, 0.3) == pytest.approx(expected, rel=0.03)
    assert delay_change(cur, cur, w, 0.3) == pytest.approx(0.0, abs=1e-12)


def test_the_margin_as_flown_pays_for_a_lower_low_pass(synthetic):
    """The filters are in the loop the margins are read from: the same gains lose phase
    margin to a 10 Hz gyro low-pass and gain some with an 80 Hz one."""
    noise, model, tu, *_ = synthetic
    plant = model.continuous
    cur = noise.current
    same = margins_with(tu, plant, lambda om: 1.0)["pm_deg"]
    assert same == pytest.approx(tu.check.flown_margins.pm_deg, abs=0.5)
    for fc, sign in ((10.0, -1), (80.0, 1)):
        new = replace(cur, gyro_lpf_hz=fc)
        pm = margins_with(tu, plant, lambda om, n=new: gyro_change(cur, n, om, 0.37))
        assert sign * (pm["pm_deg"] - same) > 3.0, (fc, pm, same)


def test_joint_design_takes_the_harmonics_down_and_keeps_the_margin(synthetic):
    noise, model, tu, jd, params, *_ = synthetic
    harmonics = [r for r in jd.peaks if r["kind"].startswith("motor harmonic")]
    assert {r["kind"] for r in harmonics} >= {"motor harmonic 1", "motor harmonic 2"}
    assert all(r["attenuation_db"] >= 30.0 for r in harmonics), harmonics
    assert jd.filters.notches, "a harmonic notch is designed"
    n = jd.filters.notches[0]
    assert n.mode == 1 and n.ref == pytest.approx(0.37, abs=0.05)  # follows the throttle
    assert n.freq_hz == pytest.approx(150 * math.sqrt(0.37 / 0.35), rel=0.05)
    a = jd.axes["roll"]
    # margins with the chosen filters exactly in the loop, the redesigned gains
    assert a["margins"]["pm_deg"] >= PM_WANTED - 2.0, a["margins"]
    assert a["tune"].margins["flown_pm_deg"] == a["margins"]["pm_deg"]
    assert (
        a["filter_lag_deg"]["feedback"] > 0
        and a["filter_lag_deg"]["d"] > a["filter_lag_deg"]["feedback"]
    )
    # the notch removes the harmonics the 20 Hz low-pass let through, and the D term is
    # traded with the gains: at most half the current gains' noise
    dn = a["dterm_noise"]
    assert dn["traded"] and dn["chosen"] <= 0.5 * dn["current"], dn
    # every filter parameter that changes says why
    names = {c["name"] for c in jd.changes}
    assert "INS_HNTCH_FREQ" in names and all(c["reason"] for c in jd.changes)
    assert any(line.startswith("roll: ") and "phase margin" in line and "from the filter" in line
               for line in jd.lines), jd.lines  # fmt: skip
    assert any(line.startswith("gyro low-pass") and "harmonic" in line for line in jd.lines)


def test_each_candidate_reports_its_margin_loss_and_noise(synthetic):
    """The trade is visible: every screened low-pass with its worst margin loss, its
    attenuation shortfall and its D-term noise; lower cutoffs cost more margin."""
    *_, jd, _, _, _ = synthetic
    table = sorted(jd.candidates, key=lambda c: c["gyro_lpf_hz"])
    assert len(table) >= 2 and sum(c["chosen"] for c in table) == 1
    losses = [c["worst_pm_loss_deg"] for c in table]
    assert losses == sorted(losses, reverse=True), table
    chosen = next(c for c in table if c["chosen"])
    assert chosen["within_budget"] and chosen["attenuation_met"]


def test_the_gains_are_designed_on_the_plant_with_the_filters_lag(synthetic):
    """A slower gyro low-pass makes the redesign slower: its lag enters the plant's delay."""
    noise, model, tu, _, params, loop, how = synthetic
    slow = replace(noise.current, gyro_lpf_hz=12.0)
    w = tu.check.flown_margins.w_gain_cross
    dtau = delay_change(noise.current, slow, w, noise.hover)
    assert dtau > 0.004
    tu_slow, _ = redesign("roll", model, dtau, how, loop, 20.0)
    assert tu_slow.params and abs(tu_slow.lam) < abs(tu.lam)
    pm = margins_with(tu_slow, model.continuous,
                            lambda om: gyro_change(noise.current, slow, om, noise.hover))  # fmt: skip
    assert pm["pm_deg"] >= PM_WANTED - 3.0, pm


def test_real_log_notch_and_margins_with_a_sitl_model():
    """The real ArduCopter 4.3.7 flight (post-filter batches, a throttle notch at 110 Hz on
    two harmonics, 20 Hz low-pass) with a roll-like model of ArduCopter's SITL: the screened
    design keeps the current margin within the budget, moves the notch onto the motors'
    fundamental near 59 Hz and says why for every change."""
    _, work = report.analyse(REAL)
    noise = joint.NoiseStudy.from_analysis(work)
    assert not noise.measured_pre
    jd = screened_on_sitl_model(noise, work)
    assert jd.filters.notches and 50.0 < jd.filters.notches[0].freq_hz < 70.0
    changes = {c["name"]: c for c in jd.changes}
    assert changes["INS_HNTCH_FREQ"]["old"] == 110.0
    assert all(c["reason"] for c in jd.changes)
    a = jd.axes["roll"]
    loss = a["margins"]["pm_current_filters_deg"] - a["margins"]["pm_deg"]
    assert loss <= PM_BUDGET_DEG + 0.5, a["margins"]
    assert a["dterm_noise"]["predicted_from"].startswith("post-filter")
    assert all(r["pre_is_estimate"] for r in jd.peaks)


def test_sitl_log_prediction_at_the_peaks():
    """ArduCopter SITL's vibrating GYR log (pre and post at 1 kHz): the notch chosen takes
    the motor peak 30 dB down and the D term gets quieter than with the vehicle's filters."""
    _, work = report.analyse(SITL_GYR)
    noise = joint.NoiseStudy.from_analysis(work)
    jd = screened_on_sitl_model(noise, work)
    motor = [r for r in jd.peaks if r["kind"].startswith("motor harmonic")]
    assert motor and all(r["attenuation_db"] >= 30.0 for r in motor), motor
    dn = jd.axes["roll"]["dterm_noise"]
    # the same gains with the vehicle's filters ("first_design": no current gains given)
    assert dn["chosen"] < dn["first_design"], dn


def test_a_design_that_changes_fltd_says_so_and_why():
    """The gain design flies ArduCopter's default FLTD (or twice it), never the vehicle's
    own 30 Hz: the change is in the axis's notes with the old and new value and why."""
    from hexagcs.tune.pipeline import tune_axis

    params = {"ATC_RAT_RLL_FLTD": 30.0}
    loop = ArduCopter().tuning_loop(params)
    how = how_for(params)
    tu = tune_axis("roll", p2_model().continuous, loop, autopilot="arducopter",
                   settings=how["settings"], overshoot_max=how["overshoot_max"])  # fmt: skip
    new = tu.params["ATC_RAT_RLL_FLTD"]
    assert new != 30.0
    note = next(n for n in tu.notes if n.startswith("ATC_RAT_RLL_FLTD"))
    assert f"30 → {new:g} Hz" in note and ": " in note


def test_fast_gyro_logging_for_the_flight_per_autopilot():
    """What a campaign sets for a flight whose mission asks for the fast gyro: on ArduCopter
    the batch sampler on every firmware (raw IMU logging's GYR and ACC streams overran the
    SITL's logger at 10x, which dropped half the records and left the design one batch),
    with a reboot to allocate it; hexa-sitl's GYR."""
    from types import SimpleNamespace

    from hexagcs.autopilots import HexaSitl

    # a mission that chose its messages (missions/arducopter_hexa.toml: RATE and ATT)
    mission = SimpleNamespace(params={"LOG_BITMASK": 2.0}, path="onboard", manoeuvres=(),
                              position_hold=True, fast_gyro_log=True)  # fmt: skip
    ac = ArduCopter()
    for before in ({"LOG_BITMASK": 2.0, "INS_RAW_LOG_OPT": 0.0}, {"LOG_BITMASK": 2.0}):
        got = ac.campaign_params(before, mission)
        assert got["INS_LOG_BAT_MASK"] == 1.0 and got["INS_LOG_BAT_OPT"] == 4.0
        assert "INS_RAW_LOG_OPT" not in got
        mask = int(got["LOG_BITMASK"])
        assert mask & (1 << 4) and not mask & (1 << 19)  # CTUN; no IMU_RAW stream
        assert not mask & (1 << 12)  # nor the PID messages (80 kB/s of vehicle time)
        # the sampler is allocated at boot: switched on, the campaign reboots for it
        assert ac.campaign_reboot_params(before, got) == ["INS_LOG_BAT_MASK"]
    on = {"LOG_BITMASK": 2.0, "INS_LOG_BAT_MASK": 1.0, "INS_LOG_BAT_OPT": 4.0}
    assert "INS_LOG_BAT_MASK" not in ac.campaign_params(on, mission)
    assert ac.campaign_reboot_params(on, ac.campaign_params(on, mission)) == []
    # put back to 0 after the flight: no reboot (the sampler stops)
    assert ac.campaign_reboot_params(on, {"INS_LOG_BAT_MASK": 0.0}) == []
    plain = ac.campaign_params({"LOG_BITMASK": 2.0},
                               SimpleNamespace(**{**vars(mission), "fast_gyro_log": False}))  # fmt: skip
    assert "INS_RAW_LOG_OPT" not in plain and "INS_LOG_BAT_MASK" not in plain
    assert ac.campaign_reboot_params({"LOG_BITMASK": 2.0}, plain) == []
    assert HexaSitl().campaign_params({}, mission)["INS_RAW_LOG_OPT"] == 8.0
    assert HexaSitl().campaign_reboot_params({}, {"INS_RAW_LOG_OPT": 8.0}) == []


def test_a_notch_switched_on_goes_first_and_needs_a_reboot_on_arducopter():
    from hexagcs.autopilots.hexa_sitl.filters import HexaSitlFilters

    new = {"INS_HNTCH_ENABLE": 1.0, "INS_HNTCH_FREQ": 60.0, "INS_HNTCH_HMNCS": 3.0}
    ap = ArduPilotFilters()
    assert ap.enabling_params(new, {"INS_HNTCH_ENABLE": 0.0}) == {"INS_HNTCH_ENABLE": 1.0}
    assert ap.enabling_params(new, {"INS_HNTCH_ENABLE": 1.0}) == {}
    before = {"INS_HNTCH_ENABLE": 0.0, "INS_HNTCH_FREQ": 80.0, "INS_HNTCH_HMNCS": 3.0}
    assert ap.reboot_params(before, new) == ["INS_HNTCH_ENABLE"]
    assert ap.reboot_params({**before, "INS_HNTCH_ENABLE": 1.0}, new) == []
    assert HexaSitlFilters().reboot_params(before, new) == []


def test_too_little_fast_gyro_is_refused_before_any_design():
    """A flight whose logger kept a batch or two of the gyro says too little of the noise:
    no filters are designed from it (the autotune then keeps the vehicle's)."""
    from hexagcs.errors import HexaError

    g = synthetic_log()
    g.batches = g.batches[:2]
    _, work = report.analyse_gyro(g)
    noise = joint.NoiseStudy.from_analysis(work)
    with pytest.raises(HexaError, match="too little to design filters"):
        joint.design(noise, {}, ArduCopter().tuning_loop(g.params), g.params)


def test_each_axis_keeps_its_own_error_filter():
    """ArduCopter's yaw runs an error filter (ATC_RAT_YAW_FLTE 2.5 Hz) that roll has not
    (0): the joint design keeps each axis's, in the parameters, the noise it screens and
    the lag it reports. It took roll's for every axis, reported yaw's FLTE going 2.5 → 0
    and screened yaw's D term without it (three times noisier than flown)."""
    g = synthetic_log()
    g.params.update({"ATC_RAT_RLL_FLTE": 0.0, "ATC_RAT_YAW_FLTE": 2.5})
    _, work = report.analyse_gyro(g)
    noise = joint.NoiseStudy.from_analysis(work)
    params = dict(g.params)
    loop = ArduCopter().tuning_loop(params)
    how = how_for(params, "yaw")
    model = load_model(YAW_MODEL)
    tu, _ = tune_from_models("yaw", [model], model, loop, **how)
    jd = joint.design(noise, {"yaw": joint.AxisInput(model, tu, how)}, loop, params,
                      redesign_gains=False)  # fmt: skip
    assert jd.params["ATC_RAT_YAW_FLTE"] == 2.5
    assert "ATC_RAT_YAW_FLTE" not in {c["name"] for c in jd.changes}
    own = ArduCopter().filter_model().from_params(params, 1000.0, "yaw")
    chosen = on_axis(jd.filters, own, jd.axes["yaw"]["dterm_lpf_hz"])
    assert chosen.error_lpf_hz == 2.5 and chosen.axis == "yaw"
