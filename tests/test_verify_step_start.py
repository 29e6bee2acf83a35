"""Where a verification step starts: read from the rate target itself, from its crossing of
half the step back to where that rise began, so that a target that sat off zero before the
step does not stretch the step's rise.

``tests/data/arducopter_sitl_verify_pitch_offset.npz`` is the pitch rate step of a
``benchmarks/arducopter_autotune.py`` verification on ArduCopter's SITL (speedup 10; a
20°/s ACRO stick step, 400 Hz: ``t``, ``y`` RATE.P, ``ref`` RATE.PDes, ``recorded``) whose
logged target sat at 1.6-1.9°/s for 55 ms before the stick moved; the ``.json`` holds the
pitch and ACRO parameters it flew with and the model its gains were designed on
(``gyrofd(1,0,20)``). Measured from where that offset began, the flight's rise read 50.6 ms
against the 20.4 ms predicted.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal as sps

from hexagcs.autopilots import profile_by_key
from hexagcs.continuous import as_continuous
from hexagcs.tune.steps import (
    STEP_DEG_S,
    measure_step,
    step_from_record,
    step_hold_s,
    step_length_s,
)

DATA = Path(__file__).parent / "data"
OFFSET = DATA / "arducopter_sitl_verify_pitch_offset"
RATE = math.radians(STEP_DEG_S)
GC = {"num": [900.0], "den": [1.0, 30.0, 900.0]}  # ωn 30 rad/s, ζ 0.5


def _predicted_pitch(doc: dict) -> dict[str, float]:
    """The verification's pitch step as autotune predicted it: the flown gains' AC_PID on
    the model designed on, driven through ACRO's shaping and attitude correction."""
    profile = profile_by_key("arducopter")
    model = profile.loop_model()
    params = doc["params"]
    hold = step_hold_s(
        profile,
        "pitch",
        STEP_DEG_S,
        step_length_s(doc["closed_loop"], profile.verify_step_s["pitch"]),
    )
    rec = model.verification_step(
        as_continuous(doc["plant"]),
        model.flown_controller(params, "pitch"),
        params,
        "pitch",
        RATE,
        hold,
    )
    return step_from_record(rec["t"], rec["y"], rec["ref"], amplitude=RATE)


def test_a_target_that_sat_off_zero_before_the_step_does_not_stretch_its_rise():
    doc = json.loads(OFFSET.with_suffix(".json").read_text())
    z = np.load(OFFSET.with_suffix(".npz"))
    # the target left zero 55 ms before the stick's step and sat at 1.6-1.9°/s
    assert np.degrees(z["ref"][2:24]).min() > 1.5 and np.degrees(z["ref"][2:24]).max() < 2.0
    flown = measure_step(OFFSET.with_suffix(".npz"), doc["closed_loop"], STEP_DEG_S, 45.6)
    predicted = _predicted_pitch(doc)
    assert predicted["rise_s"] == pytest.approx(0.0204, abs=0.0005)  # what autotune said
    assert flown["rise_s"] == pytest.approx(predicted["rise_s"], rel=0.15), (flown, predicted)
    assert abs(flown["overshoot_pct"] - predicted["overshoot_pct"]) <= 5.0, (flown, predicted)
    # the design's loop on the logged target is read from the same start and agrees too
    assert flown["designed_on_target_rise_s"] == pytest.approx(flown["rise_s"], rel=0.15)
    assert flown["log_gap_s"] == 0.0


def _loop(t: np.ndarray, ref: np.ndarray) -> np.ndarray:
    sysd = sps.cont2discrete((GC["num"], GC["den"]), float(t[1] - t[0]), method="zoh")
    return sps.lfilter(np.ravel(sysd[0]), np.ravel(sysd[1]), ref)


@pytest.mark.parametrize("offset_share", [0.12, -0.08])
def test_a_step_after_an_offset_is_measured_from_the_offset(offset_share):
    # the same loop flies a clean 20°/s step, and the same step after its target sat at
    # an offset for 0.3 s: measured from the offset it rose, the step is the clean one
    fs = 400.0
    t = np.arange(int(1.0 * fs)) / fs
    clean_ref = np.where(t >= 0.35, RATE, 0.0)
    clean = step_from_record(t, _loop(t, clean_ref), clean_ref, amplitude=RATE)
    offset = offset_share * RATE
    ref = np.where(t >= 0.35, RATE, np.where(t >= 0.05, offset, 0.0))
    y = _loop(t, ref)
    step = step_from_record(t, y, ref, amplitude=RATE)
    # (the loop has settled on the offset before the step: the step is from there)
    assert y[int(0.35 * fs) - 1] == pytest.approx(offset, rel=0.02)
    assert step["rise_s"] == pytest.approx(clean["rise_s"], abs=1.0 / fs)
    assert step["overshoot_pct"] == pytest.approx(clean["overshoot_pct"], abs=0.5)
    assert step["peak_s"] == pytest.approx(clean["peak_s"], abs=1.0 / fs)


def test_a_slewed_or_lagged_target_starts_where_it_began_to_move():
    from hexagcs.tune.steps import step_start

    z = np.load(OFFSET.with_suffix(".npz"))  # the recorded step: at the sample before its slew
    assert step_start(z["ref"], 25, float(np.median(z["ref"][25:200]))) == 23
    t = np.arange(400) / 400.0
    clean = np.where(t >= 0.1, 1.0, 0.0)
    assert step_start(clean, 40, 1.0) == 39  # the sample before the jump
    slewed = np.clip((t - 0.1) * 250.0, 0.0, 1.0)  # 4 ms to the step, as ACRO slews it
    assert step_start(slewed, int(np.argmax(slewed > 0.5)), 1.0) == 40
    lagged = np.where(t >= 0.1, 1.0 - np.exp(-(t - 0.1) / 0.15), 0.0)  # an input shaping lag
    assert step_start(lagged, int(np.argmax(lagged > 0.5)), 1.0) == 40
    down = -slewed  # a step the other way
    assert step_start(down, int(np.argmax(down < -0.5)), -1.0) == 40
    inside = np.ones(50)  # a record that starts inside the step
    assert step_start(inside, 0, 1.0) == 0
