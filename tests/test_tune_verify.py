"""Verification: a flown rate doublet scored against its reference and the designed closed
loop, and rate steps measured only where the log kept its records."""

import asyncio

import numpy as np
import pytest
from scipy import signal as sps

from hexagcs.autopilots import HexaSitl
from hexagcs.tune.autotune import (
    STEP_GAP_SHARE,
    STEP_REFLIGHTS,
    doublet_from_dataset,
    step_from_dataset,
    step_hidden_by_log_gap,
    verification_mission,
    verify,
)

GC = {"num": [144.0], "den": [1.0, 16.8, 144.0]}  # ωn 12 rad/s, ζ 0.7


def _doublet_file(tmp_path, y_of_ref):
    fs = 60.0
    t = np.arange(int(2.0 * fs)) / fs
    amp = np.radians(20.0)
    ref = np.where(t < 0.5, amp, np.where(t < 1.0, -amp, 0.0))
    path = tmp_path / "d.npz"
    np.savez(path, t=t, ref=ref, y=y_of_ref(t, ref))
    return path


def test_a_flight_that_follows_the_design_scores_near_100(tmp_path):
    def as_designed(t, ref):
        sysd = sps.cont2discrete((GC["num"], GC["den"]), t[1] - t[0], method="zoh")
        return sps.lfilter(np.ravel(sysd[0]), np.ravel(sysd[1]), ref)

    m = doublet_from_dataset(_doublet_file(tmp_path, as_designed), GC)
    assert m["design_fit_pct"] == pytest.approx(100.0, abs=1e-6)
    # ζ 0.7: the reversal, a step of twice the amplitude, overshoots by 4.6 % of it.
    assert m["peak_ratio"] == pytest.approx(1.09, abs=0.02)


def test_a_slower_flight_than_designed_scores_lower(tmp_path):
    def sluggish(t, ref):
        return sps.lfilter([0.05], [1.0, -0.95], ref)  # τ ≈ 0.33 s, far slower than the design

    m = doublet_from_dataset(_doublet_file(tmp_path, sluggish), GC)
    assert m["design_fit_pct"] < 70.0
    assert "design_fit_pct" not in doublet_from_dataset(_doublet_file(tmp_path, sluggish))


def test_verification_flies_a_step_and_a_doublet_per_axis():
    mission = verification_mission(["roll", "yaw"], HexaSitl())
    names = [(m.name, m.signal, m.input) for m in mission.manoeuvres]
    assert names == [
        ("roll_step_up", "step", "rate"),
        ("roll_doublet", "doublet", "rate"),
        ("yaw_step_up", "step", "rate"),
        ("yaw_doublet", "doublet", "rate"),
    ]


def _step_file(tmp_path, hole=None):
    """A 20°/s step flown by the design GC at 400 Hz, with the records from ``hole``
    (start, end in s after the step) dropped as a full log buffer drops them."""
    fs = 400.0
    t = np.arange(int(0.6 * fs)) / fs
    on = t >= 0.1
    ref = np.where(on, np.radians(20.0), 0.0)
    sysd = sps.cont2discrete((GC["num"], GC["den"]), 1 / fs, method="zoh")
    y = sps.lfilter(np.ravel(sysd[0]), np.ravel(sysd[1]), ref)
    recorded = np.ones_like(t)
    if hole is not None:
        gone = (t - 0.1 >= hole[0]) & (t - 0.1 < hole[1])
        recorded[gone] = 0.0
        kept = ~gone
        y, ref = np.interp(t, t[kept], y[kept]), np.interp(t, t[kept], ref[kept])
    path = tmp_path / "step.npz"
    np.savez(path, t=t, ref=ref, y=y, recorded=recorded)
    return path


def test_a_step_whose_rise_the_log_dropped_is_told_apart(tmp_path):
    whole = step_from_dataset(_step_file(tmp_path))
    assert whole["log_gap_s"] == 0.0 and not step_hidden_by_log_gap(whole)
    # ζ 0.7 at 12 rad/s: 10-90 % in about 0.18 s.
    assert whole["rise_s"] == pytest.approx(0.18, abs=0.02)
    # 80 ms gone across the rise: read across the hole, the rise is a straight line.
    holed = step_from_dataset(_step_file(tmp_path, (0.05, 0.13)))
    assert holed["log_gap_s"] == pytest.approx(0.08, abs=0.003)
    assert step_hidden_by_log_gap(holed)
    # The same hole once the step has settled leaves rise and overshoot alone.
    late = step_from_dataset(_step_file(tmp_path, (0.45, 0.49)))
    assert late["log_gap_s"] == 0.0 and late["rise_s"] == pytest.approx(whole["rise_s"])


def test_verification_flies_a_step_again_when_the_log_dropped_its_rise(start_sitl, tmp_path):
    # hexa-sitl drops 150 ms of loop-rate records in every 200 ms: no step's rise is
    # ever whole, so the step is flown 1 + STEP_REFLIGHTS times and then reported with a
    # warning. Without the holes it is flown once. (Gains that reach the step's rate, in
    # 0.14 s, unlike the defaults' proportional droop.)
    sitl = start_sitl(speedup="max")
    client = sitl.client()
    client.param_set("ATC_RAT_RLL_P", 31.0)
    client.param_set("ATC_RAT_RLL_D", 4.5)
    client.param_set("SIM_LOG_HOLE_MS", 150)
    client.param_set("SIM_LOG_HOLE_S", 0.2)
    client.close()
    flight: dict[str, float] = {}
    address = f"udpout:127.0.0.1:{sitl.port}"
    res = asyncio.run(verify(address, ["roll"], tmp_path / "v", flight=flight))["roll"]
    assert res["step_flights"] == 1 + STEP_REFLIGHTS
    assert res["log_gap_s"] > STEP_GAP_SHARE * res["rise_s"]
    assert "dropped" in res["warning"] and "roll" in res["warning"]
    z = np.load(tmp_path / "v" / res["step_dataset"])
    assert 0.0 < z["recorded"].mean() < 0.5  # a quarter of the records were kept
    assert (tmp_path / "v" / f"step-again-{STEP_REFLIGHTS}" / "manifest.json").exists()

    client = sitl.client()
    client.param_set("SIM_LOG_HOLE_MS", 0)
    client.close()
    whole = asyncio.run(verify(address, ["roll"], tmp_path / "w", flight=flight))["roll"]
    assert whole["step_flights"] == 1 and whole["log_gap_s"] == 0.0 and "warning" not in whole
    assert whole["step_dataset"] == "datasets/roll_step_up.npz"


@pytest.mark.parametrize("initial_dps", [2.0, -3.0])
def test_a_step_is_measured_from_the_rate_it_started_at(tmp_path, initial_dps):
    # The vehicle still turned at a few degrees a second when the target moved: the same
    # loop's rise and overshoot, measured from there (MATLAB's stepinfo with yinit).
    whole = step_from_dataset(_step_file(tmp_path))
    fs = 400.0
    t = np.arange(int(0.6 * fs)) / fs
    y0, y1 = np.radians(initial_dps), np.radians(20.0)
    ref = np.where(t >= 0.1, y1, y0)
    sysd = sps.cont2discrete((GC["num"], GC["den"]), 1 / fs, method="zoh")
    y = y0 + sps.lfilter(np.ravel(sysd[0]), np.ravel(sysd[1]), ref - y0)
    path = tmp_path / "moving.npz"
    np.savez(path, t=t, ref=ref, y=y, recorded=np.ones_like(t))
    moving = step_from_dataset(path)
    assert moving["rise_s"] == pytest.approx(whole["rise_s"], abs=1 / fs)
    assert moving["overshoot_pct"] == pytest.approx(whole["overshoot_pct"], abs=0.1)
    assert moving["log_gap_s"] == 0.0


def test_a_step_is_measured_without_the_levelling_that_follows_it():
    # a 20°/s step held 0.5 s, then (as ArduCopter's hover mode levels the tilt an ACRO
    # step leaves) a rate target of −70°/s: the step is what is measured
    from hexagcs.tune.advice import design_response
    from hexagcs.tune.autotune import step_from_record

    t = np.arange(0.0, 1.2, 1 / 400)
    amp = np.radians(20.0)
    ref = np.where((t >= 0.1) & (t < 0.6), amp, 0.0)
    ref = ref - np.radians(70.0) * np.exp(-(((t - 0.8) / 0.08) ** 2)) * (t > 0.62)
    y = design_response(GC, t, ref)
    alone = design_response(GC, t[t < 0.6], ref[t < 0.6])
    whole = step_from_record(t, y, ref, amplitude=amp)
    step = step_from_record(t[t < 0.6], alone, ref[t < 0.6])
    assert whole["overshoot_pct"] == pytest.approx(step["overshoot_pct"], abs=0.01)
    assert whole["rise_s"] == pytest.approx(step["rise_s"], abs=1e-4)
    assert whole["peak_s"] < 0.5
    # without the amplitude the largest target is taken for the step: the levelling, read
    # as in a record of it alone
    k = int(0.6 * 400)
    levelling = step_from_record(t, y, ref)
    assert levelling == pytest.approx(step_from_record(t[k:] - t[k], y[k:], ref[k:]))
    assert levelling["rise_s"] != pytest.approx(whole["rise_s"], rel=0.1)


def test_a_slow_designs_verification_step_lasts_until_it_has_risen():
    from hexagcs.autopilots import profile_by_key
    from hexagcs.tune.steps import STEP_RISES, step_length_s, verification_mission

    fast = {"num": [144.0], "den": [1.0, 16.8, 144.0]}  # ω 12 rad/s, ζ 0.7
    slow = {"num": [1.0], "den": [1.0, 1.4, 1.0]}  # ω 1 rad/s: 90 % after about 2.6 s
    assert step_length_s(fast, 1.5) == 1.5 and step_length_s(None, 1.5) == 1.5
    long = step_length_s(slow, 1.5)
    assert 2.4 * STEP_RISES < long < 2.9 * STEP_RISES
    mission = verification_mission(["yaw"], profile_by_key("hexa_sitl"), step_s={"yaw": long})
    (step,) = [m for m in mission.manoeuvres if m.signal == "step"]
    assert step.duration_s == pytest.approx(long, rel=1e-3)
