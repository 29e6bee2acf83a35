"""ArduCopter's roll plant fitted behind its known gyro filter, against a verification flown.

``tests/data/arducopter_sitl_roll_campaign`` holds the roll chirps (estimation and
validation, 100 Hz) of a ``hexagcs autotune missions/arducopter_hexa.toml`` on ArduCopter's
SITL, with the vehicle's roll parameters; ``arducopter_sitl_verify_roll_gains.npz`` the
verification roll step that run flew with the gains it designed (on a P2 then), and
``arducopter_sitl_verify_roll_gains.json`` the parameters it flew with.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from scipy import signal as sps

from hexagcs.autopilots import profile_by_key
from hexagcs.autopilots.arducopter.controller import ACPID, gains_from_params
from hexagcs.continuous import as_continuous
from hexagcs.ident.datafiles import read_campaign
from hexagcs.ident.filtered import STRUCTURE, fit_behind_lowpass, lowpass_den
from hexagcs.ident.pipeline import identify
from hexagcs.ident.preprocess import IdData
from hexagcs.tune.pipeline import campaign_profile, tune_dataset_axis
from hexagcs.tune.steps import step_from_record, step_hold_s

DATA = Path(__file__).parent / "data"
CAMPAIGN = DATA / "arducopter_sitl_roll_campaign"
FLOWN = DATA / "arducopter_sitl_verify_roll_gains.npz"
FLOWN_PARAMS = DATA / "arducopter_sitl_verify_roll_gains.json"
RATE = math.radians(20.0)
#: ArduPilot's AutoTune on the same SITL vehicle (benchmarks/arducopter_autotune.py, roll):
#: the rate gains, angle P and acceleration limit it saved; its verification step rose in
#: 19.6 ms, hexagcs's 32 rad/s design at the smallest KP of the −mα rule in 24.0 ms.
AUTOTUNE_ROLL = {
    "ATC_RAT_RLL_P": 0.13399,
    "ATC_RAT_RLL_I": 0.13399,
    "ATC_RAT_RLL_D": 0.00054,
    "ATC_ANG_RLL_P": 36.0,
    "ATC_ACCEL_R_MAX": 552281.0,
}


def _predicted(plant, params):
    profile = profile_by_key("arducopter")
    rec = profile.loop_model().verification_step(
        as_continuous(plant),
        ACPID(gains_from_params(params, "roll"), rate_hz=params["SCHED_LOOP_RATE"]),
        params,
        "roll",
        RATE,
        step_hold_s(profile, "roll", 20.0),
    )
    return step_from_record(rec["t"], rec["y"], rec["ref"], amplitude=RATE)


def _flown():
    z = np.load(FLOWN)
    return step_from_record(z["t"], z["y"], z["ref"], z["recorded"], amplitude=RATE)


def test_the_roll_verification_flies_as_predicted_on_the_model_designed_on():
    profile, params = campaign_profile(CAMPAIGN)
    sets, _ = read_campaign(CAMPAIGN, ("roll",))
    est, val = sets["roll"]
    tu, used, row = tune_dataset_axis("roll", est, val, None, profile, params)
    flown_params = json.loads(FLOWN_PARAMS.read_text())
    flown = _flown()
    predicted = _predicted(used.continuous, flown_params)
    # the gains that run flew (designed on a P2, predicted 31.7 % there): flown 41.1 %
    assert abs(flown["overshoot_pct"] - predicted["overshoot_pct"]) <= 5.0, (flown, predicted)
    assert abs(flown["rise_s"] / predicted["rise_s"] - 1.0) <= 0.15, (flown, predicted)
    assert used.structure == STRUCTURE and row["design_model"].startswith(STRUCTURE)
    assert tu.params and tu.margins["flown_pm_deg"] >= 50.0
    # the P2 the campaign's identification gave, without the filter's lag at the crossover
    p2 = identify(est, "process", "P2", validation=val).models[0]
    on_p2 = _predicted(p2.continuous, flown_params)
    assert flown["overshoot_pct"] - on_p2["overshoot_pct"] > 5.0, (flown, on_p2)


def test_the_plant_before_the_filter_is_recovered_from_a_chirp_resampled_from_the_loop():
    # K/(s + a) before F at 20 Hz, the input held at 400 Hz, read at 100 Hz as a campaign's
    # datasets are: the fit gives K and a back, and the sampled model simulates the record
    k, a, fc = 360.0, 2.0, 20.0
    fs_loop, fs = 400.0, 100.0
    t = np.arange(0.0, 14.0, 1.0 / fs_loop)
    rng = np.random.default_rng(3)
    exc = sps.chirp(t, 1.0, t[-1], 12.0) * 0.3
    noise = sps.lfilter([1.0], [1.0, -0.98], rng.normal(0.0, 0.001, t.size))
    num = [k * (2 * math.pi * fc) ** 2]
    ad, bd, cd, _, _ = sps.cont2discrete(
        sps.tf2ss(num, np.polymul([1, a], lowpass_den(fc)))[:4], 1.0 / fs_loop, method="zoh"
    )
    x = np.zeros(ad.shape[0])
    u = np.zeros(t.size)
    y = np.zeros(t.size)
    for i in range(t.size):
        # a P loop around it, fed by the excitation: closed-loop data as flown
        y[i] = float((cd @ x)[0]) + noise[i]
        u[i] = 0.05 * (exc[i] - y[i])
        x = ad @ x + bd[:, 0] * u[i]
    down = sps.resample_poly
    data = IdData(
        t=np.arange(t.size // 4) / fs,
        u=down(u, 1, 4, padtype="line")[: t.size // 4],
        y=down(y, 1, 4, padtype="line")[: t.size // 4],
        Ts=1.0 / fs,
        axis="roll",
        hold_ts=1.0 / fs_loop,
        r=down(exc, 1, 4, padtype="line")[: t.size // 4],
    )
    model = fit_behind_lowpass(data, fc, (0.5, 15.0))
    g = model.continuous
    # the pole below the band (0.3 Hz) is loosely placed; the response across the band,
    # the crossover's 10-11 Hz included, is the plant's
    f = np.array([2.0, 4.0, 6.0, 8.0, 10.0, 11.0])
    s = 2j * np.pi * f
    truth = num[0] / np.polyval(np.polymul([1, a], lowpass_den(fc)), s)
    ratio = np.polyval(g.num, s) / np.polyval(g.den, s) * np.exp(-s * g.delay) / truth
    assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 0.5, ratio
    phase = np.abs(np.degrees(np.angle(ratio)))
    assert phase[0] < 5.0 and np.max(phase[1:]) < 2.5, phase
    assert g.delay < 0.5e-3
    assert model.name == f"{STRUCTURE}(1,0,20)"


def test_yaw_and_other_autopilots_keep_identification_s_models():
    sets, _ = read_campaign(CAMPAIGN, ("roll",))
    est, val = sets["roll"]
    r = identify(est, "process", "P2", validation=val)
    _, params = campaign_profile(CAMPAIGN)
    arducopter = profile_by_key("arducopter")
    assert [m.structure for m in arducopter.design_models(r, params, "roll")] == [STRUCTURE]
    assert arducopter.design_models(r, params, "yaw") == []
    assert arducopter.design_models(r, {**params, "INS_GYRO_FILTER": 0.0}, "roll") == []
    assert profile_by_key("hexa-sitl").design_models(r, params, "roll") == []


def test_a_model_behind_the_filter_is_saved_read_back_and_drawn_from(tmp_path):
    from hexagcs.ident.modelfile import load_model, save_model
    from hexagcs.ident.uncertainty import continuous_covariance, model_at

    sets, _ = read_campaign(CAMPAIGN, ("roll",))
    model = fit_behind_lowpass(sets["roll"][0], 20.0, (0.1, 15.0))
    g = model.continuous
    # the parameters' map (the robust gate's draws) gives the model itself at the estimate
    at = model_at(model, model.params)
    assert np.allclose(at.num, g.num) and np.allclose(at.den, g.den)
    assert continuous_covariance(model) is not None
    back = load_model(save_model(tmp_path / "roll.json", model))
    assert back.name == model.name == f"{STRUCTURE}(1,0,20)"
    assert np.allclose(back.continuous.den, g.den) and back.continuous.delay == g.delay


def test_the_roll_design_behind_the_filter_takes_the_first_kp_on_its_locus_with_the_margin():
    from hexagcs.tune.design import PM_WANTED, tune_axis
    from hexagcs.tune.dominant_poles import design, smallest_kp
    from hexagcs.tune.margins import flown_margins

    profile, params = campaign_profile(CAMPAIGN)
    sets, _ = read_campaign(CAMPAIGN, ("roll",))
    model = fit_behind_lowpass(sets["roll"][0], params["INS_GYRO_FILTER"], (0.1, 15.0))
    loop = profile.tuning_loop(params)
    settings = profile.controller_settings(params, "roll")
    tu = tune_axis("roll", model.continuous, loop, autopilot="arducopter", settings=settings)
    # designed on the model itself: at the smallest KP of each pole pair the −mα rule
    # allows here, D came out negative, and only a reduction without the filter had designs
    assert tu.params and not tu.reduction, tu.warnings
    d = tu.design
    assert d.abscissa < d.boundary  # the other poles still left of −mα
    kp_min = smallest_kp(d.plant, d.lam, d.m)
    assert tu.kp > 1.5 * kp_min
    assert tu.margins["flown_pm_deg"] >= PM_WANTED and tu.margins["flown_gm_db"] >= 6.0
    # every smaller KP of the locus flies with less margin than wanted (or a negative D)
    fltd = tu.controller.gains.fltd_hz
    for k in profile.loop_model().kp_steps:
        if k * kp_min >= tu.kp * (1 - 1e-9):
            break
        other = design(d.plant, d.lam, d.m, kp=k * kp_min)
        if other.kd >= 0.0:
            ctl = profile.loop_model().controller(
                other.kp, other.ki, other.kd, "roll", **{**settings, "fltd_hz": fltd}
            )
            assert flown_margins(other, loop, ctl, d.plant).pm_deg < PM_WANTED, k
    # its verification step, predicted as ACRO flies it with the angle P the angle stage
    # chose for it (the documented maximum), rises within 1.2 times that of AutoTune's
    # gains with AutoTune's own angle P and acceleration limit, overshooting less
    ours = _predicted(model.continuous, {**params, **tu.params, "ATC_ANG_RLL_P": 12.0})
    autotune = _predicted(model.continuous, {**params, **AUTOTUNE_ROLL})
    assert ours["rise_s"] <= 1.2 * autotune["rise_s"], (ours, autotune)
    assert ours["overshoot_pct"] <= autotune["overshoot_pct"] + 5.0, (ours, autotune)
