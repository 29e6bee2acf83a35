"""PX4's design scored with the gyro's noise (hexagcs.autopilots.px4.plant.NoisyVerification):
the noise a campaign dataset keeps, the noisy flights side by side, and the choice of the
pole pair on a recorded PX4 SITL campaign's grey box. Pure tests, no vehicle."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from px4_greybox import greybox_record, load_greybox
from scipy import signal

from hexagcs.autopilots import PX4
from hexagcs.autopilots.px4.controller import Px4Loop, PX4RateControl, PX4RateGains
from hexagcs.autopilots.px4.plant import (
    KnownParts,
    NoisyVerification,
    axis_box,
    record_noise,
    white_noise,
)
from hexagcs.campaigns.datasets import rate_noise_spectrum, write_dataset
from hexagcs.ident.datafiles import read_npz
from hexagcs.tune.design import tune_axis


@pytest.fixture(scope="module")
def rec():
    return load_greybox()


def test_the_gyro_noise_comes_back_from_the_spectrum_a_dataset_keeps(tmp_path):
    """White noise through PX4's gyro filter, logged at 250 Hz: its spectrum above 50 Hz,
    kept in the dataset beside the columns at the mission's rate, gives the white noise
    back within a tenth; a record at 100 Hz keeps none (it cannot reach 50 Hz)."""
    known = KnownParts(rate_hz=250.0, gyro_cutoff_hz=40.0, motor_tau_s=0.05, damping=1.0)
    rng = np.random.default_rng(5)
    b, a = signal.butter(2, 40.0, fs=250.0)
    logged = signal.lfilter(b, a, rng.normal(0.0, 0.12, 2500))
    f, psd = rate_noise_spectrum(logged, 250.0)
    assert f.size > 10 and f[0] >= 50.0 and f[-1] <= 0.45 * 250.0
    assert white_noise(f, psd, known, 250.0) == pytest.approx(0.12, rel=0.1)
    assert rate_noise_spectrum(logged, 100.0)[0].size == 0
    # written with a dataset at 100 Hz and read back as the record's noise
    n = 200
    data = {k: np.zeros(n) for k in ("u", "y", "angle", "ref", "exc", "y_true", "recorded")}
    data["t"] = np.arange(n) / 100.0
    data["u"] = np.sin(data["t"])
    write_dataset(tmp_path / "roll_est", data, {"axis": "roll"}, {"noise_f": f, "noise_psd": psd})
    est = read_npz(tmp_path / "roll_est.npz", "roll")
    assert est.noise is not None and np.allclose(est.noise[1], psd)
    assert record_noise(est, known) == pytest.approx(0.12, rel=0.1)
    write_dataset(tmp_path / "old", data, {"axis": "roll"})
    assert read_npz(tmp_path / "old.npz", "roll").noise is None


def test_loops_flown_side_by_side_compute_what_one_loop_does():
    gains = PX4RateGains(k=0.4, p=1.0, i=5.0, d=0.04, ff=0.01, int_lim=0.05)
    one = PX4RateControl(gains, rate_hz=250.0)
    many = PX4RateControl(gains, rate_hz=250.0)
    rng = np.random.default_rng(2)
    ys = rng.normal(0.0, 0.5, (200, 3))
    many.reset_many(3)
    loops = [PX4RateControl(gains, rate_hz=250.0) for _ in range(3)]
    for k in range(200):
        target = 0.35 if k > 20 else 0.0
        batch = many.update_many(target, ys[k])
        each = [c.update(target, float(ys[k, j])) for j, c in enumerate(loops)]
        assert np.allclose(batch, each, atol=1e-12)
    one.reset()  # the scalar loop's own state is left alone by the batch
    assert one.update(0.0, 0.0) == 0.0


def test_the_noisy_design_picks_gains_whose_measured_overshoot_the_noise_lifts_less(rec):
    """On the grey box of a recorded PX4 SITL campaign with SIH's pitch gyro noise (read
    from a verification step's record at 250 Hz), the fastest pair with the margin (the
    choice without the noise) is predicted to measure well over 30 % once the noise is fed
    back and read as the verification reads it; scored with the noise, the design takes a
    pair predicted within the bound, at least five points lower, rising within twice the
    time."""
    z, meta = rec
    ax = "pitch"
    profile = PX4()
    params = meta["params"]
    est = greybox_record(z, meta, ax, "est")
    box = axis_box(est, params, ax, 250.0)
    step_y = z[f"{ax}_step_y"]
    noisy_est = replace(est, noise=rate_noise_spectrum(step_y, 250.0))
    noise = record_noise(noisy_est, box.known)
    assert 0.03 < noise < 0.1, noise  # SIH's pitch gyro: about 0.06 rad/s
    scorer = NoisyVerification(box, noise, ax, profile, overshoot_max=25.0, draws=8)
    loop = profile.logged_loop(profile.tuning_loop(params), [250.0])
    settings = profile.controller_settings(params, ax)
    plant = box.continuous
    old = tune_axis(ax, plant, loop, autopilot="px4", settings=settings)
    new = tune_axis(ax, plant, loop, autopilot="px4", settings=settings, predictor=scorer)
    assert new.params and new.noisy
    before = scorer(old.design, old.controller)
    after = scorer(new.design, new.controller)
    assert new.noisy["overshoot_pct"] == pytest.approx(after["overshoot_pct"])
    assert after["overshoot_pct"] <= 25.0 < before["overshoot_pct"]
    assert after["overshoot_pct"] <= before["overshoot_pct"] - 5.0
    assert abs(new.lam) < abs(old.lam)  # a slower pair: less of the noise fed back
    assert after["rise_s"] <= 2.0 * before["rise_s"]
    assert math.isfinite(after["rise_s"])


def _refined_design(rec, ax: str):
    """The noisy design of ``ax`` on the recorded campaign's grey box, scored with the
    noise its verification step carried, with the profile's bounds; and the gains the
    pole placement chose before the refinement, flown by PX4's RateControl."""
    z, meta = rec
    profile = PX4()
    params = meta["params"]
    est = greybox_record(z, meta, ax, "est")
    noisy_est = replace(est, noise=rate_noise_spectrum(z[f"{ax}_step_y"], 250.0))
    val = greybox_record(z, meta, ax, "val")
    _, _, scorer = profile.grey_box(noisy_est, val, params, ax, 250.0)
    loop = profile.logged_loop(profile.tuning_loop(params), [250.0])
    settings = profile.controller_settings(params, ax)
    tu = tune_axis(ax, scorer.box.continuous, loop, autopilot="px4", settings=settings,
                   predictor=scorer)  # fmt: skip
    d = tu.design
    placed = Px4Loop().controller(d.kp, d.ki, d.kd, ax, rate_hz=250.0, **settings)
    return tu, placed, scorer


@pytest.fixture(scope="module")
def roll_refined(rec):
    return _refined_design(rec, "roll")


def test_the_refined_roll_gains_track_better_and_overshoot_less_than_the_placed_ones(
    roll_refined,
):
    """On the recorded roll with SIH's gyro noise the pole pair the noisy design places
    is predicted to overshoot over 20 % as the verification reads it, most of it from the
    integrator; the gains refined around it (a higher KP, a lower KI) are predicted to
    overshoot within the profile's refined bound and to track the verification's step and
    doublet at least a tenth better, better than PX4's default gains too, with the loop
    as flown keeping 50° of phase margin and 6 dB of gain margin. The uploaded gains are
    the refined ones in PX4's ideal form."""
    tu, placed, scorer = roll_refined
    bound = PX4.refined_overshoot_max["roll"]
    before = scorer(tu.design, placed)
    assert before["overshoot_pct"] > bound
    after = tu.noisy
    assert after["overshoot_pct"] <= bound
    assert after["track_rms_dps"] <= 0.9 * scorer.tracking(placed)
    defaults = PX4RateControl(PX4RateGains(k=1.0, p=0.15, i=0.2, d=0.003), rate_hz=250.0)
    assert after["track_rms_dps"] <= 0.9 * scorer.tracking(defaults)
    assert tu.margins["flown_pm_deg"] >= 50.0 - 0.5 and tu.margins["flown_gm_db"] >= 6.0
    assert tu.kp > placed.gains.k and tu.ki < placed.gains.k * placed.gains.i
    assert tu.params["MC_ROLLRATE_K"] == pytest.approx(tu.kp)
    assert tu.params["MC_ROLLRATE_I"] == pytest.approx(tu.ki / tu.kp)
    assert any("refined" in n for n in tu.notes)
    assert not any("gyro's noise overshoot" in w for w in tu.warnings)


def test_feed_forward_lifts_the_refined_roll_steps_overshoot(roll_refined):
    """MC_ROLLRATE_FF pushes the torque by the target's size: on the near-integrating rate
    plant the integrator has to take it back, so the refined gains with FF 0.02 (one of
    the candidates) are predicted to overshoot more than without: the design leaves it
    at 0."""
    tu, _, scorer = roll_refined
    assert tu.params["MC_ROLLRATE_FF"] == 0.0
    ctl = tu.controller
    with_ff = PX4RateControl(replace(ctl.gains, ff=0.02), rate_hz=ctl.rate_hz)
    assert scorer(tu.design, with_ff)["overshoot_pct"] > tu.noisy["overshoot_pct"] + 1.0


def test_yaw_is_scored_with_the_noise_and_its_refined_gains_overshoot_less(rec):
    """Yaw is designed with the gyro's noise too (the profile gives it a scorer): the
    fastest yaw pair with the margin on the recorded campaign is predicted over 15 % (its
    KI nine times its KP); the gains refined around it within 12 %, at least five points
    lower, tracking no worse than a twentieth over the placed gains', with the margin."""
    z, meta = rec
    profile = PX4()
    params = meta["params"]
    est = greybox_record(z, meta, "yaw", "est")
    noisy_est = replace(est, noise=rate_noise_spectrum(z["yaw_step_y"], 250.0))
    val = greybox_record(z, meta, "yaw", "val")
    _, _, scorer = profile.grey_box(noisy_est, val, params, "yaw", 250.0)
    assert scorer is not None and scorer.refined_bound == PX4.refined_overshoot_max["yaw"]
    loop = profile.logged_loop(profile.tuning_loop(params), [250.0])
    settings = profile.controller_settings(params, "yaw")
    plant = scorer.box.continuous
    placed = tune_axis("yaw", plant, loop, autopilot="px4", settings=settings)
    before = scorer(placed.design, placed.controller)
    assert before["overshoot_pct"] > 15.0
    ctl, after = scorer.refine(placed.design, placed.controller, plant)
    assert after["overshoot_pct"] <= 12.0
    assert after["overshoot_pct"] <= before["overshoot_pct"] - 5.0
    assert after["track_rms_dps"] <= 1.05 * scorer.tracking(placed.controller)
    assert after["track_rms_dps"] == pytest.approx(scorer.tracking(ctl))
    g = ctl.gains
    assert g.k * g.i < placed.ki  # the integrator it came from
