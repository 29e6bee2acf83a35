"""PX4's grey-box rate plant (hexagcs.autopilots.px4.plant) on a recorded PX4 SITL campaign
and on synthetic data: pure tests, no vehicle."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from px4_greybox import greybox_record, load_greybox
from scipy import signal

from hexagcs.autopilots import PX4
from hexagcs.autopilots.px4.plant import (
    KnownParts,
    axis_box,
    fit_axis,
    fit_grey_box,
    flown_step,
    gyro_noise,
    model_frf_check,
    noisy_flown_step,
)
from hexagcs.continuous import ContinuousModel


@pytest.fixture(scope="module")
def rec():
    return load_greybox()


def identified(meta, axis: str) -> ContinuousModel:
    m = meta["axes"][axis]["identified"]
    return ContinuousModel(m["num"], m["den"], m["delay"])


def test_the_known_parts_come_from_the_vehicle_parameters():
    params = {"IMU_GYRO_CUTOFF": 30.0, "SIH_T_TAU": 0.04, "SIH_KDW": 0.05, "SIH_IZZ": 0.02}
    k = KnownParts.from_params(params, "yaw", 250.0)
    assert (k.gyro_cutoff_hz, k.motor_tau_s, k.damping) == (30.0, 0.04, pytest.approx(2.5))
    # a real vehicle: no SIH parameters, so the motor and the body are fitted
    real = KnownParts.from_params({"IMU_GYRO_CUTOFF": 40.0}, "roll", 400.0)
    assert real.motor_tau_s is None and real.damping is None
    # the continuous gyro filter is PX4's bilinear LowPassFilter2p over the band
    w = 2 * math.pi * np.linspace(1.0, 12.0, 23)
    num, den = k.gyro_filter()
    analog = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    assert np.max(np.abs(np.degrees(np.angle(analog / k.gyro_response(w))))) < 0.5


def test_a_fit_on_a_simulated_plant_finds_its_gain_and_delay():
    known = KnownParts(rate_hz=250.0, gyro_cutoff_hz=40.0, motor_tau_s=0.05, damping=1.0)
    fs, n = 250.0, 2500
    t = np.arange(n) / fs
    rng = np.random.default_rng(3)
    u = signal.chirp(t, 1.0, t[-1], 12.0) * 0.1 + 0.002 * rng.standard_normal(n)
    num, den = known.gyro_filter()
    den = np.polymul(np.polymul([0.05, 1.0], [1.0, 1.0]), den)
    truth_delay = 0.006  # one and a half samples
    sysd = signal.cont2discrete((120.0 * num, den), 1 / fs, method="zoh")
    y = signal.dlsim((sysd[0].ravel(), sysd[1], 1 / fs), u)[1].ravel()
    y = np.interp(t - truth_delay, t, y, left=0.0)
    box = fit_grey_box(u, y, u, fs, known, hold_ts=1 / fs)
    assert box.gain == pytest.approx(120.0, rel=0.03)
    assert box.delay_s == pytest.approx(truth_delay, abs=0.0008)
    assert box.fitted == ("gain", "delay_s")


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_the_grey_box_meets_the_excitation_instrument_response_better_than_the_old_model(rec, axis):
    z, meta = rec
    est, val = greybox_record(z, meta, axis, "est"), greybox_record(z, meta, axis, "val")
    model, info = fit_axis(est, val, meta["params"], axis, 250.0)
    assert model.name == "greybox(px4)"
    assert info["fitted"] == ["gain", "delay_s"]  # the lags are SIH's parameters
    # SIH's explicit step leads the continuous lags by up to a sample; nothing lags more
    assert -0.004 <= info["Td_s"] <= 0.002
    band = info["band_hz"]
    assert band[0] <= 3.0 and band[1] >= 6.0  # around the crossover
    old = model_frf_check(SimpleNamespace(continuous=identified(meta, axis)), est, 250.0)
    assert info["phase_rms_deg"] < old.phase_rms_deg
    assert info["phase_rms_deg"] < 7.0
    assert model.fit_sim > 60.0


def test_roll_and_pitch_share_one_gain_as_the_quad_is_symmetric(rec):
    z, meta = rec
    gains = [
        fit_axis(greybox_record(z, meta, ax, "est"), greybox_record(z, meta, ax, "val"), meta["params"], ax,
                 250.0)[1]["K"]
        for ax in ("roll", "pitch")
    ]  # fmt: skip
    assert gains[0] == pytest.approx(gains[1], rel=0.05)


def test_the_grey_box_predicts_px4s_own_pitch_step_within_five_points(rec):
    z, meta = rec
    ax = "pitch"
    a = meta["axes"][ax]
    model, _ = fit_axis(greybox_record(z, meta, ax, "est"), greybox_record(z, meta, ax, "val"), meta["params"],
                        ax, 250.0)  # fmt: skip
    t, ref = z[f"{ax}_step_t"], z[f"{ax}_step_ref"]
    amp = math.radians(a["step_deg_s"])
    pred = flown_step(model.continuous, a["px4_gains"], ax, t, ref, amp, a["smoothed_hz"])
    assert abs(pred["overshoot_pct"] - a["measured_overshoot_pct"]) <= 5.0
    assert pred["rise_s"] == pytest.approx(a["measured_rise_s"], rel=0.25)


def test_autotune_designs_px4_on_the_grey_box(rec):
    from hexagcs.tune.pipeline import tune_dataset_axis

    z, meta = rec
    ax = "pitch"
    est, val = greybox_record(z, meta, ax, "est"), greybox_record(z, meta, ax, "val")
    profile = PX4()
    params = {**meta["params"], **meta["axes"][ax]["px4_gains"]}
    loop = profile.logged_loop(profile.tuning_loop(params), [250.0])
    tu, used, row = tune_dataset_axis(ax, est, val, None, profile, params, None, 3.0, loop)
    assert used.name == "greybox(px4)" and tu.params
    assert row["grey_box"]["fitted"] == ["gain", "delay_s"]


def test_with_the_gyro_noise_the_grey_box_predicts_px4s_own_steps_within_five_points(rec):
    """PX4's own gains flew their verification steps 1.5-8 points above what the noise-free
    models predict (the noise through the smoothing the steps are read with); with SIH's
    gyro noise, read from each step's record above 50 Hz, fed back through the gyro filter,
    the grey box's median measured step comes within five points on every axis, where the
    noise-free models identification chose miss roll and yaw by more."""
    z, meta = rec
    misses_old = []
    for ax in ("roll", "pitch", "yaw"):
        a = meta["axes"][ax]
        box = axis_box(greybox_record(z, meta, ax, "est"), meta["params"], ax, 250.0)
        t, y, ref = z[f"{ax}_step_t"], z[f"{ax}_step_y"], z[f"{ax}_step_ref"]
        noise = gyro_noise(t, y, box.known)
        assert 0.01 < noise < 0.2, (ax, noise)  # SIH's gyro: 0.03 (yaw) to 0.14 (roll)
        amp = math.radians(a["step_deg_s"])
        pred = noisy_flown_step(box, a["px4_gains"], ax, t, ref, amp, a["smoothed_hz"], noise)
        assert abs(pred["overshoot_pct"] - a["measured_overshoot_pct"]) <= 5.0, (ax, pred)
        old = flown_step(identified(meta, ax), a["px4_gains"], ax, t, ref, amp, a["smoothed_hz"])
        misses_old.append(abs(old["overshoot_pct"] - a["measured_overshoot_pct"]) > 5.0)
    assert misses_old == [True, False, True]
