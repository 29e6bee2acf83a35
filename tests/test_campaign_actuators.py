"""The controls the motors delivered, recovered from their outputs through a fitted mixer
(hexagcs.campaigns.actuators), and what that does to a saturated campaign's datasets."""

import dataclasses
import json

import numpy as np
import pytest

from hexagcs.autopilots.hexa_sitl import HEXA_SITL_SIGNALS
from hexagcs.campaigns import actuators
from hexagcs.campaigns.datasets import Window, cut, with_delivered_controls
from hexagcs.campaigns.headless import fly_headless
from hexagcs.campaigns.mission import parse_mission
from hexagcs.ident import closedloop
from hexagcs.ident.datafiles import read_campaign
from hexagcs.ident.truth import truth_response
from hexagcs.logfiles.dataflash import read_messages

# a hexarotor X: roll, pitch, yaw and throttle weights of each rotor, as (4.16) has them
AZ = np.radians([30, 90, 150, 210, 270, 330])
SPIN = np.array([1, -1, 1, -1, 1, -1])
MIX = np.column_stack((-np.sin(AZ), np.cos(AZ), -SPIN, np.ones(6)))


def _pwm(controls, mix=MIX, quantise=True):
    u = np.clip(controls @ mix.T, -100.0, 100.0)
    pwm = 1500.0 + 5.0 * u
    return np.rint(pwm) if quantise else pwm


def _controls(n, yaw_amp, seed=0):
    rng = np.random.default_rng(seed)
    c = np.column_stack((rng.normal(0, 10, n), rng.normal(0, 10, n), rng.normal(0, yaw_amp, n),
                         rng.normal(5.0, 3.0, n)))  # fmt: skip
    return c


def test_a_linear_mixer_is_recovered_from_the_records_nothing_clipped():
    c = _controls(2000, 40.0)
    pwm = np.column_stack((_pwm(c), np.zeros(len(c)), np.zeros(len(c))))  # 8 channels, 2 unused
    fit = actuators.fit_mixer(c, pwm, 1000.0, 2000.0)
    assert fit is not None and fit.linear
    assert fit.used.tolist() == [True] * 6 + [False] * 2
    np.testing.assert_allclose(fit.matrix[:6], 5.0 * MIX, atol=0.01)
    np.testing.assert_allclose(fit.offset[:6], 1500.0, atol=0.5)
    assert fit.n_fit < len(c)  # the clipped records were left out


def test_delivered_controls_are_the_logged_ones_until_a_motor_clips_and_then_less():
    c = _controls(2000, 60.0, seed=1)
    pwm = _pwm(c)
    fit = actuators.fit_mixer(c, pwm, 1000.0, 2000.0)
    delivered, clipped = actuators.delivered_controls(fit, c, pwm, 1000.0, 2000.0)
    assert 0.05 < clipped.mean() < 0.9
    np.testing.assert_array_equal(delivered[~clipped], c[~clipped])
    # where the mixer clipped, the yaw the motors made is smaller than the one asked for
    big = clipped & (np.abs(c[:, 2]) > 90)
    assert big.any()
    # (never more than asked, to the outputs' whole-microsecond steps; mostly far less)
    assert np.all(np.abs(delivered[big, 2]) <= np.abs(c[big, 2]) + 0.3)
    assert np.mean(np.abs(delivered[big, 2]) < np.abs(c[big, 2]) - 1.0) > 0.5
    # and it is what the clipped outputs make: their yaw moment over the yaw column's norm
    col = MIX[:, 2]
    made = ((pwm[big] - 1500.0) / 5.0) @ col / (col @ col)
    np.testing.assert_allclose(delivered[big, 2], made, atol=0.2)


def test_a_mixer_that_is_not_linear_is_not_used():
    c = _controls(2000, 20.0, seed=2)
    # a thrust curve: the output goes with the square root of the demand, as ArduCopter's does
    u = np.clip(c @ MIX.T, -100.0, 100.0)
    pwm = 1000.0 + 1000.0 * np.sqrt((u + 100.0) / 200.0)
    fit = actuators.fit_mixer(c, pwm, 1000.0, 2000.0)
    assert fit is not None and not fit.linear
    log = {"VCTL": {"TimeUS": np.arange(len(c)) * 1000,
                    **{f: c[:, k] for k, f in enumerate(("Up", "Uq", "Ur", "Uw"))}},
           "RCOU": {"TimeUS": np.arange(len(c)) * 1000,
                    **{f"C{i + 1}": pwm[:, i] for i in range(6)}}}  # fmt: skip
    same, clipped, mixer = with_delivered_controls(log, HEXA_SITL_SIGNALS)
    assert same is log and clipped is None and mixer is None


def test_too_few_clear_records_give_no_mixer():
    c = _controls(30, 400.0, seed=3)
    assert actuators.fit_mixer(c, _pwm(c), 1000.0, 2000.0) is None
    with pytest.raises(ValueError):
        actuators.fit_mixer(c, _pwm(c)[:-1], 1000.0, 2000.0)


# The thesis's yaw sweep (Table 5.1) shortened: 15 deg/s on the yaw-rate reference up to
# 2 Hz holds the virtual control at its limit, where the mixer clips the motors.
YAW_ONLY = """
[mission]
name = "yaw_saturating"
path = "onboard"
rate_hz = 50
angle_limit_deg = 25
altitude_m = 10
settle_s = 5
gap_s = 5

[[manoeuvre]]
name = "yaw_chirp"
axis = "yaw"
input = "rate"
signal = "chirp"
amplitude = 15
f_start_hz = 0.8
f_stop_hz = 2.0
duration_s = 60
noise = 0.1
filter_hz = 2.0
use = "estimation"

[[manoeuvre]]
name = "yaw_doublet"
axis = "yaw"
input = "rate"
signal = "doublet"
amplitude = 15
pulse_s = 1.0
filter_hz = 2.0
use = "validation"
"""


def _worst_error_db(data, truth, band):
    est = closedloop.excitation_response(data.u, data.y, data.r, data.fs)
    keep = (est.f >= band[0]) & (est.f <= band[1])
    h, _ = truth_response(truth, est.f[keep])
    w = 2 * np.pi * est.f[keep]
    zoh = (1 - np.exp(-1j * w * data.Ts)) / (1j * w * data.Ts)
    return float(np.max(np.abs(20 * np.log10(np.abs(est.H[keep] / (h * zoh))))))


def test_a_saturated_sweep_is_identified_from_what_the_motors_delivered(tmp_path):
    mission = parse_mission(YAW_ONLY, tmp_path / "m.toml")
    camp = fly_headless(mission, tmp_path / "c", seed=1)
    manifest = json.loads((camp / "manifest.json").read_text())
    chirp = next(d for d in manifest["datasets"] if d["manoeuvre"] == "yaw_chirp")
    assert chirp["saturated"] > 0.1 and chirp["motors_at_limit"] > 0.1
    sets, truths = read_campaign(camp)
    delivered = sets["yaw"][0]
    # the same window cut from the log as logged, without the motors' outputs
    log = read_messages(camp / "flight1.bin", HEXA_SITL_SIGNALS.messages())
    window = Window(mission.manoeuvres[0], chirp["start_us"], chirp["end_us"])
    u_logged = cut(log, window, mission.rate_hz, HEXA_SITL_SIGNALS)["u"]
    assert u_logged.shape == delivered.u.shape and np.max(np.abs(u_logged)) <= 100.0 + 5.0
    assert np.mean(np.abs(delivered.u) < np.abs(u_logged) - 1.0) > 0.05
    band = (0.9, 1.8)
    err_delivered = _worst_error_db(delivered, truths["yaw"], band)
    err_logged = _worst_error_db(dataclasses.replace(delivered, u=u_logged), truths["yaw"], band)
    assert err_logged > 1.2, err_logged  # the clipping taken in as dynamics
    assert err_delivered < 1.0 and err_delivered < 0.7 * err_logged, (err_delivered, err_logged)


def test_identification_keeps_the_input_whose_closed_loop_fits_validate_better(tmp_path):
    from pathlib import Path

    from hexagcs.campaigns.mission import load_mission
    from hexagcs.ident.pipeline import _as_input, identify
    from hexagcs.ident.truth import compare_to_truth

    thesis = Path(__file__).parent.parent / "missions" / "thesis_sim.toml"
    camp = fly_headless(load_mission(thesis), tmp_path / "c", seed=1)
    sets, truths = read_campaign(camp)
    kept = {}
    # the yaw sweep reached 2 Hz, the roll sweep 5 Hz
    for axis, band in (("yaw", (0.3, 2.0)), ("roll", (0.3, 4.0))):
        est, val = sets[axis]
        assert est.u_logged is not None and val.u_logged is not None
        r = identify(est, validation=val, structure=["arx", "fd"])
        kept[axis] = r.choice["input"]
        logged = kept[axis] == "logged"
        np.testing.assert_array_equal(r.raw_est.u, est.u_logged if logged else est.u)
        assert r.choice["reason"].count("input: ") == 1
        other = identify(_as_input(est, not logged), validation=_as_input(val, not logged),
                         structure=["arx", "fd"])  # fmt: skip
        near = compare_to_truth(r.best, truths[axis], band, hold_ts=r.est.hold_ts)
        far = compare_to_truth(other.best, truths[axis], band, hold_ts=r.est.hold_ts)
        assert near.mag_max_db < far.mag_max_db, (axis, near.summary(), far.summary())
    # what the motors delivered on yaw (the clipping cost it 1.7 dB as logged); the logged
    # output on roll (there, the delivered torque overstated by the thrust's square law)
    assert kept == {"yaw": "delivered", "roll": "logged"}
