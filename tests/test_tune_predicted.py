"""Like with like on hexa-sitl: the verification is judged against the step its own loop
flies, not against the design's continuous closed loop.

The models and gains are those `hexagcs autotune missions/thesis_sim.toml` (seed 2)
identified and designed: on them the design's own step Gc(s) of (6.3) rose 0.22 s on
pitch where the verification flew 0.156 s, and promised 23 % overshoot on yaw where it
flew 17 %. The vehicle's loop (60 Hz, its derivative filter Tf = 1/30 s, its integrator
and output limits) flies what the verification measured.
"""

from __future__ import annotations

import functools
import math

import pytest

from hexagcs.autopilots.hexa_sitl.controller import onboard_controller
from hexagcs.autopilots.loops import loop_model
from hexagcs.tune.analysis import designed_step_metrics
from hexagcs.tune.autotune import step_from_record
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.dominant_poles import design
from hexagcs.tune.plant import Plant

PITCH = Plant((1.517789766800721,), (1.0, 4.445147644137253, -1.382194721144039), 0.012669)
YAW = Plant(
    (0.05432845803220921, 0.023120660500255165),
    (1.0, 4.965630402473477, 1.9571426078672662, -0.28636226215940686),
    0.016087,
)


@functools.cache
def _design(plant, lam):
    return design(plant, lam, 3.0)


def _verification(plant, lam, loop=None):
    d = _design(plant, lam)
    ctl = onboard_controller(d.kp, d.ki, d.kd, loop or OnboardLoop())
    rec = loop_model("hexa_sitl").verification_step(plant, ctl, {}, "pitch", math.radians(20), 1.5)
    return d, step_from_record(rec["t"], rec["y"], rec["ref"])


def test_the_vehicles_loop_rises_faster_than_the_design_promises():
    d, flown = _verification(PITCH, complex(-2.1, 2.1424))
    own = designed_step_metrics(d)
    assert own.rise_s == pytest.approx(0.217, abs=0.005)
    # the verification of these gains measured 0.156 s and 21.4 %
    assert flown["rise_s"] == pytest.approx(0.156, rel=0.05)
    assert abs(flown["overshoot_pct"] - 21.4) < 3.0
    # the derivative filter and the 60 Hz hold make the difference: the same gains in a
    # loop close to the continuous one (fast, with a negligible filter) fly the design
    fast = OnboardLoop(rate_hz=3000.0, tf=1e-5, imax=1e9, out_max=1e9, sim_rate_hz=6000.0)
    _, near = _verification(PITCH, complex(-2.1, 2.1424), fast)
    assert near["rise_s"] == pytest.approx(own.rise_s, rel=0.03)


def _flown(plant, gains, loop):
    ctl = onboard_controller(*gains, loop)
    rec = loop_model("hexa_sitl").verification_step(plant, ctl, {}, "yaw", math.radians(20), 1.5)
    return step_from_record(rec["t"], rec["y"], rec["ref"])


def test_the_integrator_limit_makes_yaw_fly_calmer_than_designed():
    # designed on the model's reduction (two poles and a delay): Gc(s) promised 23.2 %
    # and 0.43 s; the verification measured 17.4 % and 0.488 s
    gains = (283.300491247685, 296.83558245820336, 44.17460309519857)
    flown = _flown(YAW, gains, OnboardLoop())
    assert abs(flown["overshoot_pct"] - 17.4) < 3.0
    assert flown["rise_s"] == pytest.approx(0.488, rel=0.05)
    # the 20°/s step drives the output past ATC_OUT_MAX and the integrator into IMAX:
    # without those limits the same loop flies the design's overshoot
    linear = _flown(YAW, gains, OnboardLoop(imax=1e9, out_max=1e9))
    assert linear["overshoot_pct"] > 22.0
    assert linear["rise_s"] < 0.9 * flown["rise_s"]
