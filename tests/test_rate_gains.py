"""The rate-gain layout: one order for the parameters, the kernel, the rate loop and the ground."""

import dataclasses

import numpy as np
import pytest

from hexagcs.tune.gains import OnboardGains, gains_from_params
from sitl.core import pack_controller
from sitl.fast import layout as L
from sitl.flight import attitude, rate_gains
from sitl.flight.pid import PID_SIZE, pid_update
from sitl.params import defaults

# A distinct value per axis and gain, so any slot read in the wrong place shows.
VALUES = {
    rate_gains.param_name(axis, key): 1.0 + 10 * a + j / 10
    for a, axis in enumerate(rate_gains.AXES)
    for j, key in enumerate(rate_gains.KEYS)
}


def test_the_vehicle_declares_each_axis_in_layout_order():
    declared = [p.name for p in attitude.PARAMS if p.name.startswith("ATC_RAT_")]
    assert declared == [n for axis in rate_gains.AXES for n in rate_gains.param_names(axis)]
    assert rate_gains.RG_SIZE == len(rate_gains.KEYS) == 6


def test_the_controller_vector_holds_each_gain_in_its_named_slot():
    params = defaults() | VALUES
    cp = pack_controller(params, 60.0)
    blocks = (L.CP_RAT_RLL, L.CP_RAT_PIT, L.CP_RAT_YAW)
    assert blocks[0] == L.CP_RAT0 and L.CP_RAT_END == blocks[-1] + rate_gains.RG_SIZE
    for axis, block in zip(rate_gains.AXES, blocks, strict=True):
        for key in rate_gains.KEYS:
            slot = block + getattr(rate_gains, f"RG_{key}")
            assert cp[slot] == VALUES[rate_gains.param_name(axis, key)], (axis, key)
    # The slots after the rate gains are the next parameters, not left-over gains.
    assert cp[L.CP_THR_EXPO] == params["THR_EXPO"]


def test_the_rate_loop_reads_each_slot_as_its_gain():
    gains = np.zeros(rate_gains.RG_SIZE)
    gains[rate_gains.RG_P] = 2.0
    gains[rate_gains.RG_I] = 5.0
    gains[rate_gains.RG_D] = 0.3
    gains[rate_gains.RG_MU] = 0.01
    gains[rate_gains.RG_IMAX] = 4.0  # binds: K_I·∫e reaches 4 after 60 of the 90 steps
    gains[rate_gains.RG_SPW] = 0.5  # halves the reference's derivative kick
    ref, meas, ts, out_max = 1.0, 0.2, 1 / 60, 100.0
    mem_loop, mem_pid = np.zeros(PID_SIZE), np.zeros(PID_SIZE)
    for _ in range(90):
        got = attitude.rate_loop(mem_loop, 0, gains, ref, meas, ts, out_max, 0.0, 1.0)
        want = pid_update(
            mem_pid, 0, ref, meas, kp=2.0, ki=5.0, kd=0.3, mu=0.01, spw=0.5, imax=4.0,
            out_max=out_max, ts=ts, extra=0.0,
        )  # fmt: skip
        assert got == pytest.approx(want, rel=1e-15)
    assert 5.0 * mem_loop[0] == pytest.approx(4.0)  # IMAX was the one that limited


def test_the_ground_names_its_gains_by_the_layout():
    names = [f.name for f in dataclasses.fields(OnboardGains) if f.name != "axis"]
    assert names == [k.lower() for k in rate_gains.KEYS]
    g = gains_from_params(VALUES, "pitch")
    assert list(g.params()) == list(rate_gains.param_names("PIT"))
    assert g.params() == {n: VALUES[n] for n in rate_gains.param_names("PIT")}
