"""Verification on a vehicle whose rate is noisy: the step's peak is not read off the
noise. A step whose noise is over 5 % of it is flown again larger, and a noisy step and
its prediction are read through the same zero-phase low-pass."""

import asyncio
import math

import numpy as np
import pytest
from scipy import signal as sps

from hexagcs.autopilots import PX4, HexaSitl
from hexagcs.tune.autotune import verify
from hexagcs.tune.steps import (
    NOISE_SHARE,
    STEP_DEG_S,
    STEP_MAX_DEG_S,
    STEP_TILT_DEG,
    louder_step,
    measure_step,
    smoothed,
    smoothing_hz,
    step_from_record,
    step_hold_s,
    step_rate_deg_s,
    verification_mission,
)

GC = {"num": [900.0], "den": [1.0, 30.0, 900.0]}  # ωn 30 rad/s, ζ 0.5: 16 % overshoot
FS = 250.0


def _step(rate_dps: float, noise_rad_s: float, seed: int = 1):
    t = np.arange(int(0.8 * FS)) / FS
    ref = np.where(t >= 0.1, math.radians(rate_dps), 0.0)
    sysd = sps.cont2discrete((GC["num"], GC["den"]), 1 / FS, method="zoh")
    y = sps.lfilter(np.ravel(sysd[0]), np.ravel(sysd[1]), ref)
    # white noise through a 40 Hz low-pass, as a gyro filter leaves it
    b, a = sps.butter(2, 40.0, fs=FS)
    n = sps.lfilter(b, a, np.random.default_rng(seed).normal(size=t.size))
    return t, y + noise_rad_s * n / np.std(n), ref


def test_the_step_grows_with_the_noise_within_its_bounds():
    assert step_rate_deg_s(None) == STEP_DEG_S
    assert step_rate_deg_s(math.radians(0.2)) == STEP_DEG_S  # 1 % of 20°/s: as it is
    assert step_rate_deg_s(math.radians(2.0)) == pytest.approx(2.0 / NOISE_SHARE)
    assert step_rate_deg_s(math.radians(10.0)) == STEP_MAX_DEG_S
    assert louder_step({"noise_pct": 3.0, "step_deg_s": 20.0}) is None
    assert louder_step({"noise_pct": 10.0, "step_deg_s": 20.0}) == pytest.approx(40.0)
    # at its largest already: nothing to fly again
    assert louder_step({"noise_pct": 10.0, "step_deg_s": STEP_MAX_DEG_S}) is None


def test_a_larger_step_is_held_shorter_so_the_tilt_stays_bounded():
    px4 = PX4()
    assert step_hold_s(px4, "roll", STEP_DEG_S) == px4.verify_step_s["roll"]
    hold = step_hold_s(px4, "roll", 60.0)
    assert hold < px4.verify_step_s["roll"] and 60.0 * hold <= STEP_TILT_DEG + 1e-9
    assert step_hold_s(px4, "yaw", 60.0) == px4.verify_step_s["yaw"]  # no tilt
    mission = verification_mission(["roll"], px4, doublets=False, rates={"roll": 60.0})
    (m,) = mission.manoeuvres
    assert m.amplitude == pytest.approx(60.0) and m.duration_s == pytest.approx(hold)


def test_a_long_roll_step_is_held_no_longer_than_its_tilt_allows():
    # A slow design asks for a long step (step_length_s): yaw gets it, roll and pitch only
    # as long as the profile's standard step tilts the vehicle.
    hexa = HexaSitl()
    standard = hexa.verify_step_s["roll"]
    assert step_hold_s(hexa, "roll", STEP_DEG_S, 10.0) == pytest.approx(standard)
    assert step_hold_s(hexa, "pitch", 10.0, 10.0) == pytest.approx(2 * standard)
    assert step_hold_s(hexa, "yaw", STEP_DEG_S, 10.0) == 10.0


def test_the_smoothing_follows_the_dominant_pair_not_a_slow_tail():
    from hexagcs.tune.pipeline import AxisTune

    tu = AxisTune("roll", lam=complex(-7.0, 7.0), designed={"rise_s": 0.23})
    quick = smoothing_hz(tu)
    assert quick == pytest.approx(1.0 / 0.23, rel=0.15)
    # the same pair whose step creeps its last tenth for seconds: the same cut-off
    tu.designed = {"rise_s": 3.4}
    assert smoothing_hz(tu) == pytest.approx(quick)
    assert smoothing_hz(AxisTune("roll", designed={"rise_s": 0.5})) == pytest.approx(2.0)
    assert smoothing_hz(AxisTune("roll")) is None


def test_the_zero_phase_low_pass_leaves_the_step_where_it_is():
    t, y, ref = _step(20.0, 0.0)
    clean = step_from_record(t, y, ref)
    ys = smoothed(t, y, 1.0 / clean["rise_s"])
    quiet = step_from_record(t, ys, ref)
    assert quiet["rise_s"] == pytest.approx(clean["rise_s"], rel=0.1)
    assert abs(quiet["overshoot_pct"] - clean["overshoot_pct"]) < 2.0
    assert abs(quiet["peak_s"] - clean["peak_s"]) <= 2 / FS


def test_a_noisy_step_is_read_through_the_low_pass_and_a_larger_one_reads_true(tmp_path):
    t, y0, ref = _step(20.0, 0.0)
    truth = step_from_record(t, y0, ref)["overshoot_pct"]
    cutoff = 1.0 / step_from_record(t, y0, ref)["rise_s"]
    errors = {}
    for rate in (20.0, 60.0):
        raw, read = [], []
        for seed in range(8):
            t, y, ref = _step(rate, math.radians(3.0), seed)
            path = tmp_path / f"s{rate:g}_{seed}.npz"
            np.savez(path, t=t, y=y, ref=ref)
            raw.append(step_from_record(t, y, ref)["overshoot_pct"] - truth)
            m = measure_step(path, None, rate, cutoff)
            assert m["step_deg_s"] == rate and m["noise_cutoff_hz"] == cutoff
            assert m["smoothed_hz"] == cutoff  # 3°/s of noise is over 2 % of either step
            read.append(m["overshoot_pct"] - truth)
        errors[rate] = (np.median(raw), np.median(read))
    # read off the noise, a 20°/s step's peak stands far above the loop's
    assert errors[20.0][0] > 15.0
    # smoothing and a larger step each take most of that away
    assert errors[20.0][1] < 0.6 * errors[20.0][0]
    assert abs(errors[60.0][1]) < 5.0


def test_a_quiet_step_is_read_as_it_is(tmp_path):
    t, y, ref = _step(20.0, math.radians(0.1))
    path = tmp_path / "q.npz"
    np.savez(path, t=t, y=y, ref=ref)
    m = measure_step(path, None, 20.0, 15.0)
    assert m["noise_pct"] < 2.0 and "smoothed_hz" not in m
    assert m["overshoot_pct"] == pytest.approx(step_from_record(t, y, ref)["overshoot_pct"])


def test_a_noisy_vehicle_flies_its_step_again_larger(start_sitl, tmp_path):
    # hexa-sitl's gyro with 0.15 rad/s of white noise (its default 0.005): the 20°/s step's
    # rate is too noisy to read, so the step is flown again at up to 60°/s, held shorter,
    # and measured there, quieter in proportion to the step. (The gains reach the step's
    # rate in about 0.14 s.)
    sitl = start_sitl(speedup="max")
    client = sitl.client()
    client.param_set("ATC_RAT_RLL_P", 31.0)
    client.param_set("ATC_RAT_RLL_D", 4.5)
    client.param_set("SIM_GYR_RND", 0.15)
    client.close()
    address = f"udpout:127.0.0.1:{sitl.port}"
    res = asyncio.run(verify(address, ["roll"], tmp_path / "v", smooth_hz={"roll": 7.0}))["roll"]
    assert res["noise_pct_at_20dps"] > 100.0 * NOISE_SHARE
    assert res["step_deg_s"] > 1.2 * STEP_DEG_S and res["step_flights"] == 2
    assert res["step_dataset"] == "step-larger/datasets/roll_step_up.npz"
    ratio = res["step_deg_s"] / STEP_DEG_S
    assert res["noise_pct"] == pytest.approx(res["noise_pct_at_20dps"] / ratio, rel=0.5)
    z = np.load(tmp_path / "v" / res["step_dataset"])
    assert np.max(np.abs(z["ref"])) == pytest.approx(math.radians(res["step_deg_s"]), rel=0.05)
    assert math.isfinite(res["rise_s"]) and math.isfinite(res["overshoot_pct"])
    # what the profile holds for a quiet vehicle is left alone: one flight at 20°/s
    assert verification_mission(["roll"], HexaSitl()).manoeuvres[0].amplitude == STEP_DEG_S


def test_noise_on_the_first_sample_is_not_taken_for_a_dropped_start(tmp_path):
    # a record snapped to the excitation starts with the step (hexa-sitl's): its first
    # rate sample, 3°/s of noise off on a 20°/s step, is no sign that the log dropped
    # the step's start once the noise is known
    t, y, ref = _step(20.0, math.radians(3.0), seed=2)
    t, y, ref = t[25:] - t[25], y[25:].copy(), ref[25:]
    y[0] = math.radians(4.0)
    assert step_from_record(t, y, ref)["log_gap_s"] == math.inf
    path = tmp_path / "s.npz"
    np.savez(path, t=t, y=y, ref=ref)
    m = measure_step(path, None, 20.0, 15.0)
    assert m["smoothed_hz"] == 15.0 and m["log_gap_s"] == 0.0
    # a rate truly moving at the start still is
    y[:5] += math.radians(12.0)
    np.savez(path, t=t, y=y, ref=ref)
    assert measure_step(path, None, 20.0, 15.0)["log_gap_s"] == math.inf
