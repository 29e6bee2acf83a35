"""A vibrating hexa-sitl and its onboard notch, seen by ``hexagcs filters`` in its log: the
motor harmonics where the simulated rotors put them, and the notch's attenuation in the
post-filter gyro what hexagcs's model of ArduPilot's filters predicts."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hexagcs.cli import main
from hexagcs.filters import analysis, report, spectra
from hexagcs.logfiles import dataflash

RESONANCE_HZ = 230.0
PARAMS = {
    # vibration: the fundamental and second harmonic of the rotor rate, a frame resonance
    "SIM_VIB_MOT_MAX": 20.0,
    "SIM_VIB_MOT_HMNC": 3,
    "SIM_VIB_MOT_MULT": 0.7,
    "SIM_VIB_FREQ_X": RESONANCE_HZ,
    "SIM_VIB_FREQ_Y": RESONANCE_HZ,
    "SIM_VIB_FREQ_AMP": 6.0,
    # a flight controller's filters: ArduPilot's low-pass and a throttle notch at hover
    "INS_GYRO_FLT_ORD": 2,
    "INS_HNTCH_ENABLE": 1,
    "INS_HNTCH_MODE": 1,
    "INS_HNTCH_FREQ": 64.0,
    "INS_HNTCH_REF": 0.544,
    "INS_HNTCH_BW": 32.0,
    "INS_HNTCH_ATT": 40.0,
    "INS_HNTCH_HMNCS": 3,
    # every IMU sample, pre- and post-filter
    "INS_RAW_LOG_OPT": 8,
}


def _fly(start_sitl) -> object:
    sitl = start_sitl()
    c = sitl.client()
    for name, value in PARAMS.items():
        ack = c.param_set(name, value)
        assert ack is not None and ack.param_value == pytest.approx(value), name
    c.takeoff(1.5)
    assert c.wait_sim(12.0)
    assert c.disarm(force=True).result == 0
    c.wait_sim(0.3)
    logs = sorted((sitl.state_dir / "logs").glob("*.BIN"))
    assert logs, "no log written"
    return logs[-1]


def _rotor_hz(path, t0: float, t1: float) -> float:
    """Mean rotor rate (Hz) over [t0, t1] from the log's SIMR records."""
    log = dataflash.read(path, types=("SIMR",))
    s = log.topic("SIMR")
    omega = np.mean([np.asarray(s[f"O{i}"], float) for i in range(1, 7)], axis=0)
    sel = (s.t >= t0) & (s.t <= t1)
    return float(omega[sel].mean() / (2 * np.pi))


def test_hexagcs_filters_on_a_vibrating_hexa_sitl(start_sitl, capsys):
    path = _fly(start_sitl)
    rep, work = report.analyse(path, crossover_hz=10.0)
    assert rep["source"] == "GYR"
    assert rep["sample_rate_hz"] == pytest.approx(540.0, rel=1e-3)
    assert rep["batches"]["pre_filter"] >= 5 and rep["batches"]["post_filter"] >= 5
    g = work["g"]
    # the hover once settled: the last three batches of each kind (the same samples)
    steady = g.pre()[-3:]
    steady_post = [b for b in g.post() if any(b.t0 == s.t0 for s in steady)]
    assert len(steady_post) == 3
    f1 = _rotor_hz(path, steady[0].t0, steady[-1].t1)
    assert 55.0 < f1 < 75.0
    thr = float(np.mean([g.throttle_of(b) for b in steady]))
    # the log's RPM records (the rotors' mean) give hexagcs the rotor speed of each batch
    assert g.rotor_of(steady[-1]) == pytest.approx(f1, rel=0.01)

    # the harmonic peaks where the rotors put them (within a bin and a half), told apart
    # from the frame resonance where it was set (the climb's batches move the harmonics)
    res = rep["resolution_hz"]
    hover_peaks = [p.f_hz for p in work["hover_peaks"]]
    for f in (f1, 2 * f1, RESONANCE_HZ):
        assert min(abs(p - f) for p in hover_peaks) < 1.5 * res, (f, hover_peaks)
    kinds = {
        p["kind"]
        for b in rep["throttle"]["bins"]
        for p in b["peaks"]
        if abs(p["f_hz"] - f1) < 1.5 * res
    }
    assert kinds == {"motor harmonic 1"}, kinds
    assert any(abs(f - RESONANCE_HZ) < 1.5 * res for f in rep["throttle"]["fixed_resonances_hz"])

    # the onboard filters attenuate each harmonic in the logged post-filter gyro by what
    # hexagcs's digital filter model of ArduPilot's predicts (its filters run on the logged
    # pre-filter samples, the notch following the logged throttle), within 1 dB; the notch's
    # own share, beyond the low-pass's gain, is deep
    current = work["current"]
    assert current.notches and current.gyro_lpf_hz == 20.0
    pre, post = spectra.welch(steady), spectra.welch(steady_post)
    model = spectra.welch(analysis.refilter(g, current, steady))
    lpf_only = replace(current, notches=())
    for f in (f1, 2 * f1):
        measured = post.level_db(f) - pre.level_db(f)
        predicted = model.level_db(f) - pre.level_db(f)
        assert measured == pytest.approx(predicted, abs=1.0), f
        assert measured - lpf_only.gyro_gain_db([f], thr)[0] < -25.0, f
    # the resonance is left to the low-pass: no notch there
    measured = post.level_db(RESONANCE_HZ) - pre.level_db(RESONANCE_HZ)
    assert measured == pytest.approx(lpf_only.gyro_gain_db([RESONANCE_HZ], thr)[0], abs=2.0)

    # and the command line reads the log as it reads ArduCopter's
    assert main(["filters", str(path)]) == 0
    out = capsys.readouterr().out
    assert "GYR, 540 Hz" in out and "motor harmonic 1" in out
