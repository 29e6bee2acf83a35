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
    assert rate_gains.RG_SIZE == len(rate_gains.KEYS) == 7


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
    gains[rate_gains.RG_SPP] = 0.25  # a quarter of the reference in the P term
    ref, meas, ts, out_max = 1.0, 0.2, 1 / 60, 100.0
    mem_loop, mem_pid = np.zeros(PID_SIZE), np.zeros(PID_SIZE)
    for _ in range(90):
        got = attitude.rate_loop(mem_loop, 0, gains, ref, meas, ts, out_max, 0.0, 1.0)
        want = pid_update(
            mem_pid, 0, ref, meas, kp=2.0, ki=5.0, kd=0.3, mu=0.01, spw=0.5, spp=0.25, imax=4.0,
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


def test_the_set_point_weights_act_on_the_reference_alone():
    """u = KP(b·r − y) + KI·Ts·Σ(r − y) + KD·d(c·r − y) by hand, against the vehicle's PID
    with b = SPP 0.6 and c = SPW 0.3 (the integral keeps the error), then the kernel's rate
    loop reading them from the slots the parameters fill."""
    kp, ki, kd, mu, ts = 3.0, 4.0, 0.5, 0.02, 1 / 60
    b, c = 0.6, 0.3
    tf = kd * mu
    rng = np.random.default_rng(4)
    refs, meas = rng.uniform(-1, 1, 40), rng.uniform(-1, 1, 40)
    mem = np.zeros(PID_SIZE)
    integral, d, ed_prev = 0.0, 0.0, 0.0
    for r, y in zip(refs, meas, strict=True):
        integral += ts * (r - y)
        ed = c * r - y
        d = (tf * d + ed - ed_prev) / (tf + ts)
        ed_prev = ed
        want = kp * (b * r - y) + ki * integral + kd * d
        got = pid_update(mem, 0, r, y, kp, ki, kd, mu, c, b, 1e9, 1e9, ts, 0.0)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
    # the kernel reads the weights from the slots the parameters fill
    params = defaults() | {"ATC_RAT_RLL_SPP": b, "ATC_RAT_RLL_SPW": c}
    cp = pack_controller(params, 60.0)
    assert cp[L.CP_RAT_RLL + rate_gains.RG_SPP] == b
    assert cp[L.CP_RAT_RLL + rate_gains.RG_SPW] == c
    gains = cp[L.CP_RAT_RLL : L.CP_RAT_PIT]
    m1, m2 = np.zeros(PID_SIZE), np.zeros(PID_SIZE)
    p = params
    for r, y in zip(refs, meas, strict=True):
        got = attitude.rate_loop(m1, 0, gains, r, y, ts, 100.0, 0.0, 1.0)
        want = pid_update(
            m2, 0, r, y, p["ATC_RAT_RLL_P"], p["ATC_RAT_RLL_I"], p["ATC_RAT_RLL_D"],
            p["ATC_RAT_RLL_MU"], c, b, p["ATC_RAT_RLL_IMAX"], 100.0, ts, 0.0,
        )  # fmt: skip
        assert got == want


def test_the_proportional_weight_is_declared_beside_the_derivatives():
    declared = {p.name: p for p in attitude.PARAMS}
    for axis in rate_gains.AXES:
        spp = declared[rate_gains.param_name(axis, "SPP")]
        assert (spp.default, spp.min, spp.max) == (1.0, 0.0, 1.0)
        assert "proportional" in spp.doc
        assert spp.check(1.5) is not None and spp.check(0.4) is None
