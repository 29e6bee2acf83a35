"""Axes identified in worker processes, and resampling after the low-pass (closed-loop
SITL data, where oversampling biases ARX)."""

from pathlib import Path

import numpy as np
import pytest

from hexagcs.autopilots.hexa_sitl import HEXA_SITL_SIGNALS
from hexagcs.campaigns.datasets import Window, write_datasets
from hexagcs.campaigns.manoeuvres import signal as man_signal
from hexagcs.campaigns.manoeuvres import to_si
from hexagcs.campaigns.mission import load_mission, parse_mission
from hexagcs.ident import identify
from hexagcs.ident.batch import AxisJob, identify_axes
from hexagcs.ident.datafiles import read_npz
from hexagcs.ident.errors import IdentError
from hexagcs.ident.report import write_report
from hexagcs.ident.synthetic import ROLL_RATE_TF, exp_chirp, plant_data
from sitl.headless import Scenario, run_scenario

SMOKE = Path(__file__).parent.parent / "missions" / "smoke.toml"


def _synthetic(seed: int):
    num, den = ROLL_RATE_TF
    est = plant_data(exp_chirp(0.1, 5.0, 40.0, 60.0, seed=seed), 1 / 60, num=num, den=den,
                     noise_std=0.002, seed=seed + 1, axis="roll")  # fmt: skip
    val = plant_data(exp_chirp(0.1, 5.0, 20.0, 60.0, seed=seed + 2), 1 / 60, num=num, den=den,
                     noise_std=0.002, seed=seed + 3, axis="roll")  # fmt: skip
    return AxisJob(est, val)


def test_workers_give_the_serial_models_and_figures(tmp_path):
    jobs = [_synthetic(0), _synthetic(10)]
    kw = dict(structure=["arx", "process"], detrend=None)
    serial = identify_axes(jobs, **kw)
    parallel = identify_axes(jobs, figures_dir=tmp_path, workers=2, **kw)
    for (rs, _), (rp, figs) in zip(serial, parallel, strict=True):
        assert [m.name for m in rs.models] == [m.name for m in rp.models]
        for ms, mp in zip(rs.models, rp.models, strict=True):
            assert mp.fit_sim == pytest.approx(ms.fit_sim, abs=1e-9)
            np.testing.assert_allclose(mp.params, ms.params, rtol=1e-9, atol=1e-12)
        assert all((tmp_path / name).is_file() for name in figs.values())
    report = write_report([r for r, _ in parallel], tmp_path, figures=[f for _, f in parallel])
    text = report.read_text()
    assert text.count("![Bode") == 2


def test_an_error_in_a_worker_reaches_the_caller():
    good = _synthetic(0)
    flat = AxisJob(good.est.with_signals(np.ones(good.est.N), good.est.y), good.val)
    with pytest.raises(IdentError, match="constant"):
        identify_axes([good, flat], workers=2, structure="arx")


def test_resample_rate_checked():
    job = _synthetic(0)
    with pytest.raises(IdentError, match="alias"):
        identify(job.est, "arx", validation=job.val, resample_hz=8.0)
    with pytest.raises(IdentError, match="choose lower"):
        identify(job.est, "arx", validation=job.val, resample_hz=120.0)
    r = identify(job.est, "arx", validation=job.val, resample_hz=20.0)
    assert r.models[0].Ts == pytest.approx(0.05)


# Roll excited at the controller output, small enough to stay linear, gyro noise on. The
# controller feeds the noise back into the virtual control; above the 5 Hz low-pass the
# 60 Hz records hold nothing but that.
MISSION = """
[mission]
name = "closed_loop"
rate_hz = 60
[[manoeuvre]]
name = "chirp"
axis = "roll"
input = "output"
signal = "chirp"
amplitude = 5
f_start_hz = 0.3
f_stop_hz = 4.0
duration_s = 10
noise = 0.1
use = "estimation"
[[manoeuvre]]
name = "doublet"
axis = "roll"
input = "output"
signal = "doublet"
amplitude = 5
pulse_s = 0.5
use = "validation"
"""


def _fly_headless(mission, tmp_path, gap_s=1.0, start_altitude=5.0, **scenario):
    """Fly the mission's manoeuvres one after the other in the headless simulator (from
    hover, no ground station) and cut its datasets; returns (estimation, validation)."""
    starts, t = {}, 1.0
    for m in mission.manoeuvres:
        starts[m.name] = t
        t += m.length_s + gap_s

    def exc(t):
        v, ax = np.zeros(t.size), np.zeros(t.size, dtype=int)
        for m in mission.manoeuvres:
            on = (t >= starts[m.name]) & (t < starts[m.name] + m.length_s)
            v[on] = to_si(m, man_signal(m, t[on] - starts[m.name], np.random.default_rng(0)))
            ax[on] = m.sid_axis
        return v, ax

    log = tmp_path / "l.bin"
    run_scenario(
        Scenario(
            duration=t, start_altitude=start_altitude, excitation=exc, log_path=log, **scenario
        )
    )
    windows = [
        Window(m, int((starts[m.name] - 0.5) * 1e6), int((starts[m.name] + m.length_s + 0.5) * 1e6))
        for m in mission.manoeuvres
    ]
    write_datasets(log, windows, mission, tmp_path / "ds", 100.0, HEXA_SITL_SIGNALS)
    return (read_npz(tmp_path / "ds" / "roll_est.npz", "roll"),
            read_npz(tmp_path / "ds" / "roll_val.npz", "roll"))  # fmt: skip


def test_resampling_removes_the_closed_loop_arx_bias(tmp_path):
    mission = parse_mission(MISSION, tmp_path / "m.toml")
    est, val = _fly_headless(mission, tmp_path, params={"SIM_FLAP_K": 0.0}, seed=1)
    # The records start in trimmed hover: nothing to detrend (see preprocess.auto_detrend).
    at_60 = identify(est, "arx", validation=val, detrend=None).models[0]
    at_20 = identify(est, "arx", validation=val, detrend=None, resample_hz=20.0).models[0]
    assert at_20.Ts == pytest.approx(0.05)
    assert at_20.fit_sim > 90.0, at_20.fit_sim
    assert at_20.fit_sim > at_60.fit_sim + 5.0, (at_60.fit_sim, at_20.fit_sim)


def test_smoke_mission_roll_arx_fits_its_validation_to_90_percent(tmp_path):
    # missions/smoke.toml as the campaign flies it onboard (its height, gap, parameters
    # and seed for the sensor noise), without the take-off: the same records every run.
    # Over the noise seeds 0-9 the fit is 90.0-96.1 % (95.5 % at the mission's); flown
    # live, where each run meets other noise, 89-96 %.
    mission = load_mission(SMOKE)
    est, val = _fly_headless(mission, tmp_path, gap_s=mission.gap_s,
                             start_altitude=mission.altitude_m, params=dict(mission.params),
                             poshold=1.0, seed=mission.seed)  # fmt: skip
    assert est.fs == pytest.approx(20.0) and val.N > 50
    # from trimmed hover, as the campaign's records: nothing to detrend
    model = identify(est, "arx", validation=val, detrend=None).models[0]
    assert model.fit_sim >= 90.0, model.fit_sim
